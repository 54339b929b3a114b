// The neighbor search's AVX-512 kernels (neighbor_kernels.hpp): 16 candidates per instruction,
// compress instructions for decoding and packing (VBMI2's byte compress where present).
#include "neighbor_kernels.hpp"

#ifdef USPH_NSEARCH_X86
#include <immintrin.h>

namespace usph::engine::nsearch {
namespace {

// -- lists

__attribute__((target("avx512f"))) inline __mmask16 first_lanes_avx512(uint32_t n) {
  return n >= 16 ? static_cast<__mmask16>(0xffff) : static_cast<__mmask16>((1u << n) - 1);
}

__attribute__((target("avx512f"))) inline __m512i spread_bits_avx512(__m512i x) {
  x = _mm512_and_si512(_mm512_or_si512(x, _mm512_slli_epi64(x, 32)), _mm512_set1_epi64(0x1f00000000ffffll));
  x = _mm512_and_si512(_mm512_or_si512(x, _mm512_slli_epi64(x, 16)), _mm512_set1_epi64(0x1f0000ff0000ffll));
  x = _mm512_and_si512(_mm512_or_si512(x, _mm512_slli_epi64(x, 8)), _mm512_set1_epi64(0x100f00f00f00f00fll));
  x = _mm512_and_si512(_mm512_or_si512(x, _mm512_slli_epi64(x, 4)), _mm512_set1_epi64(0x10c30c30c30c30c3ll));
  return _mm512_and_si512(_mm512_or_si512(x, _mm512_slli_epi64(x, 2)),
                          _mm512_set1_epi64(0x1249249249249249ll));
}

// 8 keys at a time; the same arithmetic as CellGrid::coord (max/min return their second operand
// for NaN, so NaN lands in cell 0 as there).
__attribute__((target("avx512f"))) void keys_avx512(const CellGrid& grid, const PositionArrays& p,
                                                    uint32_t begin, uint32_t end, uint64_t* keys) {
  const float* axes[3] = {p.x, p.y, p.z};
  const __m512d inverse = _mm512_set1_pd(grid.inverse_cell_size[0]);  // equal on every axis (not periodic)
  const __m512d top = _mm512_set1_pd(kMaxCoord);
  uint32_t i = begin;
  for (; i + 8 <= end; i += 8) {
    __m512i key = _mm512_setzero_si512();
    __m512i coords[3] = {key, key, key};
    for (unsigned a = 0; a < grid.dimension; ++a) {
      const __m512d x = _mm512_cvtps_pd(_mm256_loadu_ps(axes[a] + i));
      __m512d q = _mm512_mul_pd(_mm512_sub_pd(x, _mm512_set1_pd(grid.origin[a])), inverse);
      q = _mm512_min_pd(_mm512_max_pd(q, _mm512_setzero_pd()), top);
      coords[a] = _mm512_cvtepu32_epi64(_mm512_cvttpd_epu32(q));
      if (!grid.dense)
        key = _mm512_or_si512(
            key, _mm512_sll_epi64(spread_bits_avx512(coords[a]), _mm_cvtsi32_si128(static_cast<int>(a))));
    }
    if (grid.dense) {  // (z ny + y) nx + x, below 2^31
      const __m512i row = _mm512_add_epi64(coords[1], _mm512_mul_epu32(coords[2], _mm512_set1_epi64(grid.cells[1])));
      key = _mm512_add_epi64(coords[0], _mm512_mul_epu32(row, _mm512_set1_epi64(grid.cells[0])));
    }
    _mm512_storeu_si512(keys + i, key);
  }
  keys_portable(grid, p, i, end, keys);
}

// Plain loads where the vector stays inside the array, masked ones at its end.
__attribute__((target("avx512f"))) inline __m512 load_run_avx512(const float* array, uint32_t array_size,
                                                                 uint32_t at, uint32_t remaining) {
  if (at + 16 <= array_size) return _mm512_loadu_ps(array + at);
  return _mm512_maskz_loadu_ps(first_lanes_avx512(remaining), array + at);
}

// Whole-vector copies; the lanes past a run are overwritten by the next run or the padding.
__attribute__((target("avx512f"))) void gather_avx512(const CellJob& job, const CandidateBuffers& b) {
  const PositionArrays& p = job.positions;
  uint32_t k = 0;
  for (uint32_t r = 0; r < job.range_count; ++r) {
    const uint32_t begin = job.ranges[r].begin, n = job.ranges[r].end - begin;
    for (uint32_t t = 0; t < n; t += 16) {
      _mm512_storeu_ps(b.x + k + t, load_run_avx512(p.x, p.count, begin + t, n - t));
      _mm512_storeu_ps(b.y + k + t, load_run_avx512(p.y, p.count, begin + t, n - t));
      if (p.z) _mm512_storeu_ps(b.z + k + t, load_run_avx512(p.z, p.count, begin + t, n - t));
    }
    k += n;
  }
  const __m512 infinity = _mm512_set1_ps(kInfinity);
  _mm512_storeu_ps(b.x + k, infinity);
  _mm512_storeu_ps(b.y + k, infinity);
  if (p.z) _mm512_storeu_ps(b.z + k, infinity);
  shift_gathered_images(job, b);
}

// Candidates k .. k + 15 closer than the radius to the query (qx, qy, qz).
template <unsigned Dim>
__attribute__((target("avx512f"))) inline __mmask16 inside_avx512(const CandidateBuffers& b, uint32_t k,
                                                                  __m512 qx, __m512 qy, __m512 qz,
                                                                  __m512 limit) {
  const __m512 dx = _mm512_sub_ps(_mm512_load_ps(b.x + k), qx);
  const __m512 dy = _mm512_sub_ps(_mm512_load_ps(b.y + k), qy);
  __m512 d2 = _mm512_fmadd_ps(dy, dy, _mm512_mul_ps(dx, dx));
  if constexpr (Dim == 3) {
    const __m512 dz = _mm512_sub_ps(_mm512_load_ps(b.z + k), qz);
    d2 = _mm512_fmadd_ps(dz, dz, d2);
  }
  return _mm512_cmp_ps_mask(d2, limit, _CMP_LT_OQ);
}

// Whole mask words from four chunk masks joined in mask registers (no shifts and ors per chunk).
template <unsigned Dim>
__attribute__((target("avx512f,avx512bw,popcnt"))) void cell_masks_avx512(const CellJob& job,
                                                                          const CandidateBuffers& b, float r2,
                                                                          uint32_t* counts) {
  gather_avx512(job, b);
  const uint32_t padded = round_up(job.candidates, kSimdWidth), words = mask_words(job.candidates);
  const PositionArrays& p = job.positions;
  const __m512 limit = _mm512_set1_ps(r2);
  uint64_t* masks = job.masks;
  for (uint32_t i = 0, self = self_position(job); i < job.count; ++i, ++self, masks += words) {
    const uint32_t q = job.first + i;
    const __m512 qx = _mm512_set1_ps(p.x[q]), qy = _mm512_set1_ps(p.y[q]);
    const __m512 qz = _mm512_set1_ps(Dim == 3 ? p.z[q] : 0.0f);
    uint32_t count = 0, base = 0;
    for (; base + 64 <= padded; base += 64) {
      const __mmask16 m0 = inside_avx512<Dim>(b, base, qx, qy, qz, limit);
      const __mmask16 m1 = inside_avx512<Dim>(b, base + 16, qx, qy, qz, limit);
      const __mmask16 m2 = inside_avx512<Dim>(b, base + 32, qx, qy, qz, limit);
      const __mmask16 m3 = inside_avx512<Dim>(b, base + 48, qx, qy, qz, limit);
      const __mmask64 word = _mm512_kunpackd(_mm512_kunpackw(m3, m2), _mm512_kunpackw(m1, m0));
      count += store_mask_word(masks, base, _cvtmask64_u64(word), self);
    }
    if (base < padded) {
      uint64_t word = 0;
      for (uint32_t k = base; k < padded; k += 16)
        word |= uint64_t{inside_avx512<Dim>(b, k, qx, qy, qz, limit)} << (k - base);
      count += store_mask_word(masks, base, word, self);
    }
    counts[i] = count;
  }
}

// The particle index of each candidate, in gathered order (b.index), a vector at a time; the
// lanes past a range are overwritten by the next one.
__attribute__((target("avx512f"))) inline void number_candidates_avx512(const CellJob& job, const CandidateBuffers& b) {
  const __m512i lane = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
  uint32_t k = 0;
  for (uint32_t r = 0; r < job.range_count; ++r) {
    const uint32_t begin = job.ranges[r].begin, n = job.ranges[r].end - begin;
    for (uint32_t t = 0; t < n; t += 16)
      _mm512_storeu_si512(b.index + k + t,
                          _mm512_add_epi32(_mm512_set1_epi32(static_cast<int>(begin + t)), lane));
    k += n;
  }
}

// Compresses 16 candidates at a time by their mask bits: no branch per neighbor. Full-width
// stores may spill past a list; the next store overwrites that, and the cell's last stores
// are masked so nothing lands outside the cell's part of the output.
__attribute__((target("avx512f,popcnt"))) void decode_avx512(const CellJob& job, const CandidateBuffers& b,
                                                             const uint32_t* offsets, uint32_t* indices) {
  number_candidates_avx512(job, b);
  const uint32_t padded = round_up(job.candidates, kSimdWidth), words = mask_words(job.candidates);
  // Positions, not pointers: `indices` is null when no particle has a neighbor.
  const uint32_t cell_end = offsets[job.count];
  const uint64_t* masks = job.masks;
  for (uint32_t i = 0; i < job.count; ++i, masks += words) {
    uint32_t at = offsets[i];
    for (uint32_t t = 0; t < padded; t += 16) {
      const auto bits = static_cast<__mmask16>(masks[t / 64] >> (t % 64));
      const __m512i packed = _mm512_maskz_compress_epi32(bits, _mm512_loadu_si512(b.index + t));
      const auto n = static_cast<uint32_t>(__builtin_popcount(bits));
      if (at + 16 <= cell_end)
        _mm512_storeu_si512(indices + at, packed);
      else
        _mm512_mask_storeu_epi32(indices + at, first_lanes_avx512(n), packed);
      at += n;
    }
  }
}

// With VBMI2, one byte-compress gives the positions of all set bits of a 64-bit word; two
// table permutes turn up to 16 of them into particle indices. Rows of more than 16 neighbors
// in one word are rare and take the extra rounds.
__attribute__((target("avx512f,avx512bw,avx512vbmi2,popcnt"))) void decode_vbmi2(const CellJob& job,
                                                                                 const CandidateBuffers& b,
                                                                                 const uint32_t* offsets,
                                                                                 uint32_t* indices) {
  number_candidates_avx512(job, b);
  static constexpr auto kByteLanes = [] {
    std::array<uint8_t, 64> lanes{};
    for (uint8_t t = 0; t < 64; ++t) lanes[t] = t;
    return lanes;
  }();
  const __m512i bit_positions = _mm512_loadu_si512(kByteLanes.data());
  const __m512i upper_half = _mm512_set1_epi32(32);
  const uint32_t words = mask_words(job.candidates);
  const uint32_t cell_end = offsets[job.count];  // positions: `indices` may be null (no pairs)
  const uint64_t* masks = job.masks;
  for (uint32_t i = 0; i < job.count; ++i, masks += words) {
    uint32_t slot = offsets[i];
    for (uint32_t w = 0; w < words; ++w) {
      const uint64_t bits = masks[w];
      const auto n = static_cast<uint32_t>(__builtin_popcountll(bits));
      __m512i positions = _mm512_maskz_compress_epi8(bits, bit_positions);  // kept in registers:
      const uint32_t* table = b.index + 64 * w;                             // a store and reload stalls
      const __m512i t0 = _mm512_loadu_si512(table), t1 = _mm512_loadu_si512(table + 16);
      const __m512i t2 = _mm512_loadu_si512(table + 32), t3 = _mm512_loadu_si512(table + 48);
      uint32_t done = 0;
      do {  // once even for n = 0: a store of nothing beats a mispredicted branch
        const __m512i at = _mm512_cvtepu8_epi32(_mm512_castsi512_si128(positions));
        positions = _mm512_alignr_epi64(_mm512_setzero_si512(), positions, 2);  // next 16 bytes
        const __m512i low = _mm512_permutex2var_epi32(t0, at, t1);
        const __m512i high = _mm512_permutex2var_epi32(t2, at, t3);
        const __m512i index = _mm512_mask_blend_epi32(_mm512_test_epi32_mask(at, upper_half), low, high);
        const uint32_t stored = std::min(n - done, 16u);
        if (slot + 16 <= cell_end)
          _mm512_storeu_si512(indices + slot, index);
        else
          _mm512_mask_storeu_epi32(indices + slot, first_lanes_avx512(stored), index);
        slot += stored;
        done += 16;
      } while (done < n);
    }
  }
}

// -- bounds

// min/max return their second operand when one is NaN, so NaN is skipped here as well.
__attribute__((target("avx512f"))) void extent_avx512(const float* values, uint32_t begin, uint32_t end,
                                                      float& lo, float& hi) {
  __m512 low = _mm512_set1_ps(lo), high = _mm512_set1_ps(hi);
  uint32_t i = begin;
  for (; i + 16 <= end; i += 16) {
    const __m512 v = _mm512_loadu_ps(values + i);
    low = _mm512_min_ps(v, low);
    high = _mm512_max_ps(v, high);
  }
  lo = _mm512_reduce_min_ps(low);
  hi = _mm512_reduce_max_ps(high);
  extent_portable(values, i, end, lo, hi);
}

// -- cells

__attribute__((target("avx512f"))) inline __m512 gap2_avx512(__m512 x, float lo, float hi) {
  const __m512 g = _mm512_max_ps(_mm512_max_ps(_mm512_sub_ps(_mm512_set1_ps(lo), x), _mm512_sub_ps(x, _mm512_set1_ps(hi))),
                                 _mm512_setzero_ps());
  return _mm512_mul_ps(g, g);
}

// The box of the cell's particles, 16 at a time (NaN skipped, as by std::min and max).
__attribute__((target("avx512f"))) CellBounds cell_box_avx512(const PositionArrays& p, uint32_t first, uint32_t end) {
  CellBounds b;
  const float* axes[3] = {p.x, p.y, p.z};
  for (int a = 0; a < 3; ++a) {
    if (!axes[a]) {
      b.lo[a] = b.hi[a] = 0.0f;
      continue;
    }
    __m512 lo = _mm512_set1_ps(kInfinity), hi = _mm512_set1_ps(-kInfinity);
    for (uint32_t i = first; i < end; i += 16) {
      const __mmask16 lanes = first_lanes_avx512(end - i);
      const __m512 v = _mm512_maskz_loadu_ps(lanes, axes[a] + i);
      lo = _mm512_mask_min_ps(lo, lanes, v, lo);
      hi = _mm512_mask_max_ps(hi, lanes, v, hi);
    }
    b.lo[a] = _mm512_reduce_min_ps(lo);
    b.hi[a] = _mm512_reduce_max_ps(hi);
  }
  return b;
}

__attribute__((target("avx512f,popcnt"))) uint32_t prune_avx512(const PositionArrays& p, const IndexRange* ranges,
                                                                uint32_t range_count, uint32_t first, uint32_t end,
                                                                float r2, uint16_t* masks, const float* box_shift) {
  const CellBounds box = shifted(cell_box_avx512(p, first, end), box_shift);
  uint32_t kept = 0;
  const __m512 limit = _mm512_set1_ps(r2);
  for (uint32_t r = 0; r < range_count; ++r) {
    const uint32_t begin = ranges[r].begin, n = ranges[r].end - begin;
    for (uint32_t t = 0; t < n; t += 16) {
      const __mmask16 lanes = first_lanes_avx512(n - t);
      const __m512 x = _mm512_maskz_loadu_ps(lanes, p.x + begin + t);
      const __m512 y = _mm512_maskz_loadu_ps(lanes, p.y + begin + t);
      __m512 d2 = _mm512_add_ps(gap2_avx512(x, box.lo[0], box.hi[0]), gap2_avx512(y, box.lo[1], box.hi[1]));
      if (p.z) d2 = _mm512_add_ps(d2, gap2_avx512(_mm512_maskz_loadu_ps(lanes, p.z + begin + t), box.lo[2], box.hi[2]));
      const __mmask16 bits = _mm512_mask_cmp_ps_mask(lanes, d2, limit, _CMP_LT_OQ);
      *masks++ = static_cast<uint16_t>(bits);
      kept += static_cast<uint32_t>(__builtin_popcount(bits));
    }
  }
  return kept;
}

// Up to four sources in one sweep over the cell's chunks: the mask, its count and the loop
// are shared. Constant sources (no data) are filled by the caller's padding pass instead.
template <uint32_t kCount>
__attribute__((target("avx512f,popcnt"))) inline void pack_group_avx512(const IndexRange* ranges,
                                                                       uint32_t range_count, const uint16_t* masks,
                                                                       const uint32_t* const* data,
                                                                       uint32_t* const* out_columns, uint32_t particles,
                                                                       uint32_t at) {
  for (uint32_t r = 0; r < range_count; ++r) {
    const uint32_t begin = ranges[r].begin, n = ranges[r].end - begin;
    for (uint32_t t = 0; t < n; t += 16) {
      const __mmask16 bits = *masks++;
      if (bits == 0) continue;
      const uint32_t j = begin + t;
      if (j + 16 <= particles) {
        for (uint32_t s = 0; s < kCount; ++s)
          _mm512_storeu_si512(out_columns[s] + at, _mm512_maskz_compress_epi32(bits, _mm512_loadu_si512(data[s] + j)));
      } else {
        for (uint32_t s = 0; s < kCount; ++s)
          _mm512_storeu_si512(out_columns[s] + at,
                              _mm512_maskz_compress_epi32(bits, _mm512_maskz_loadu_epi32(bits, data[s] + j)));
      }
      at += static_cast<uint32_t>(__builtin_popcount(bits));
    }
  }
}

__attribute__((target("avx512f,popcnt"))) void pack_avx512(const IndexRange* ranges, uint32_t range_count,
                                                            const uint16_t* masks,
                                                            const NeighborSearch::PackSource* sources,
                                                            uint32_t source_count, uint32_t particles,
                                                            uint32_t* const* columns, uint32_t at) {
  const uint32_t* data[6];
  uint32_t* out[6];
  uint32_t count = 0;
  const auto flush = [&] {
    switch (count) {
      case 1: pack_group_avx512<1>(ranges, range_count, masks, data, out, particles, at); break;
      case 2: pack_group_avx512<2>(ranges, range_count, masks, data, out, particles, at); break;
      case 3: pack_group_avx512<3>(ranges, range_count, masks, data, out, particles, at); break;
      case 4: pack_group_avx512<4>(ranges, range_count, masks, data, out, particles, at); break;
      case 5: pack_group_avx512<5>(ranges, range_count, masks, data, out, particles, at); break;
      case 6: pack_group_avx512<6>(ranges, range_count, masks, data, out, particles, at); break;
      default: break;
    }
    count = 0;
  };
  constexpr uint32_t group = 6;
  uint32_t with_data = 0;
  for (uint32_t s = 0; s < source_count; ++s) with_data += sources[s].data != nullptr;
  const uint32_t groups = (with_data + group - 1) / group;
  const uint32_t per_group = groups ? (with_data + groups - 1) / groups : 0;  // balanced: 11 -> 6 + 5
  for (uint32_t s = 0; s < source_count; ++s) {
    if (!sources[s].data) continue;
    data[count] = static_cast<const uint32_t*>(sources[s].data);
    out[count++] = columns[s];
    if (count == per_group) flush();
  }
  flush();
}

__attribute__((target("avx512f,popcnt"))) void index_avx512(const IndexRange* ranges, uint32_t range_count,
                                                             const uint16_t* masks, uint32_t* index) {
  const __m512i lane = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
  for (uint32_t r = 0; r < range_count; ++r) {
    const uint32_t begin = ranges[r].begin, n = ranges[r].end - begin;
    for (uint32_t t = 0; t < n; t += 16) {
      const __mmask16 bits = *masks++;
      const auto count = static_cast<uint32_t>(__builtin_popcount(bits));
      const __m512i packed = _mm512_maskz_compress_epi32(bits, _mm512_add_epi32(_mm512_set1_epi32(int(begin + t)), lane));
      _mm512_mask_storeu_epi32(index, first_lanes_avx512(count), packed);
      index += count;
    }
  }
}

}  // namespace

ListKernels avx512_list_kernels(unsigned dimension, bool vbmi2) {
  return {extent_avx512, keys_avx512, dimension == 3 ? cell_masks_avx512<3> : cell_masks_avx512<2>,
          vbmi2 ? decode_vbmi2 : decode_avx512};
}

CellKernels avx512_cell_kernels() { return {prune_avx512, index_avx512, pack_avx512}; }

}  // namespace usph::engine::nsearch
#endif
