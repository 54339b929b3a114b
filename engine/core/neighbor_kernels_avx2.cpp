// The neighbor search's AVX2 kernels (neighbor_kernels.hpp): 8 candidates per instruction; keys,
// bounds and decoding are the portable ones.
#include "neighbor_kernels.hpp"

#ifdef USPH_NSEARCH_X86
#include <immintrin.h>

namespace usph::engine::nsearch {
namespace {

// -- lists

template <unsigned Dim>
__attribute__((target("avx2,fma,popcnt"))) void cell_masks_avx2(const CellJob& job, const CandidateBuffers& b,
                                                                float r2, uint32_t* counts) {
  gather_portable(job, b);
  const uint32_t padded = round_up(job.candidates, kSimdWidth), words = mask_words(job.candidates);
  const PositionArrays& p = job.positions;
  const __m256 limit = _mm256_set1_ps(r2);
  uint64_t* masks = job.masks;
  for (uint32_t i = 0, self = self_position(job); i < job.count; ++i, ++self, masks += words) {
    const uint32_t q = job.first + i;
    const __m256 qx = _mm256_set1_ps(p.x[q]), qy = _mm256_set1_ps(p.y[q]);
    const __m256 qz = _mm256_set1_ps(Dim == 3 ? p.z[q] : 0.0f);
    uint32_t count = 0;
    for (uint32_t base = 0; base < padded; base += 64) {
      uint64_t word = 0;
      for (uint32_t k = base, end = std::min(padded, base + 64); k < end; k += 8) {
        const __m256 dx = _mm256_sub_ps(_mm256_loadu_ps(b.x + k), qx);
        const __m256 dy = _mm256_sub_ps(_mm256_loadu_ps(b.y + k), qy);
        __m256 d2 = _mm256_fmadd_ps(dy, dy, _mm256_mul_ps(dx, dx));
        if constexpr (Dim == 3) {
          const __m256 dz = _mm256_sub_ps(_mm256_loadu_ps(b.z + k), qz);
          d2 = _mm256_fmadd_ps(dz, dz, d2);
        }
        const auto inside = static_cast<uint32_t>(_mm256_movemask_ps(_mm256_cmp_ps(d2, limit, _CMP_LT_OQ)));
        word |= uint64_t{inside} << (k - base);
      }
      count += store_mask_word(masks, base, word, self);
    }
    counts[i] = count;
  }
}

// -- cells: compress by a permutation per 8-bit mask (the positions of its set bits,
// 3 bits each).
constexpr auto kCompress8 = [] {
  std::array<uint32_t, 256> table{};
  for (uint32_t m = 0; m < 256; ++m) {
    uint32_t packed = 0, k = 0;
    for (uint32_t b = 0; b < 8; ++b)
      if (m >> b & 1) packed |= b << (4 * k++);
    table[m] = packed;
  }
  return table;
}();

__attribute__((target("avx2"))) inline __m256i compress_permutation(uint32_t m) {
  const __m256i shifts = _mm256_setr_epi32(0, 4, 8, 12, 16, 20, 24, 28);
  return _mm256_and_si256(_mm256_srlv_epi32(_mm256_set1_epi32(int(kCompress8[m])), shifts), _mm256_set1_epi32(7));
}

__attribute__((target("avx2"))) inline __m256i first_lanes_avx2(uint32_t n) {
  return _mm256_cmpgt_epi32(_mm256_set1_epi32(int(std::min(n, 8u))), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7));
}

__attribute__((target("avx2"))) inline __m256 gap2_avx2(__m256 x, float lo, float hi) {
  const __m256 g = _mm256_max_ps(_mm256_max_ps(_mm256_sub_ps(_mm256_set1_ps(lo), x), _mm256_sub_ps(x, _mm256_set1_ps(hi))),
                                 _mm256_setzero_ps());
  return _mm256_mul_ps(g, g);
}

__attribute__((target("avx2,popcnt"))) uint32_t prune_avx2(const PositionArrays& p, const IndexRange* ranges,
                                                          uint32_t range_count, uint32_t first, uint32_t end, float r2,
                                                          uint16_t* masks, const float* box_shift) {
  const CellBounds box = shifted(cell_box(p, first, end), box_shift);
  const __m256 limit = _mm256_set1_ps(r2);
  uint32_t kept = 0;
  for (uint32_t r = 0; r < range_count; ++r) {
    const uint32_t begin = ranges[r].begin, n = ranges[r].end - begin;
    for (uint32_t t = 0; t < n; t += 16) {
      uint32_t bits = 0;
      for (uint32_t half = 0; half < 16 && t + half < n; half += 8) {
        const uint32_t j = begin + t + half;
        const __m256i lanes = first_lanes_avx2(n - t - half);
        const __m256 x = _mm256_maskload_ps(p.x + j, lanes), y = _mm256_maskload_ps(p.y + j, lanes);
        __m256 d2 = _mm256_add_ps(gap2_avx2(x, box.lo[0], box.hi[0]), gap2_avx2(y, box.lo[1], box.hi[1]));
        if (p.z) d2 = _mm256_add_ps(d2, gap2_avx2(_mm256_maskload_ps(p.z + j, lanes), box.lo[2], box.hi[2]));
        const __m256 inside = _mm256_and_ps(_mm256_cmp_ps(d2, limit, _CMP_LT_OQ), _mm256_castsi256_ps(lanes));
        bits |= static_cast<uint32_t>(_mm256_movemask_ps(inside)) << half;
      }
      *masks++ = static_cast<uint16_t>(bits);
      kept += static_cast<uint32_t>(__builtin_popcount(bits));
    }
  }
  return kept;
}

__attribute__((target("avx2,popcnt"))) void index_avx2(const IndexRange* ranges, uint32_t range_count,
                                                      const uint16_t* masks, uint32_t* index) {
  const __m256i lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
  for (uint32_t r = 0; r < range_count; ++r) {
    const uint32_t begin = ranges[r].begin, n = ranges[r].end - begin;
    for (uint32_t t = 0; t < n; t += 16) {
      const uint32_t bits = *masks++;
      for (uint32_t half = 0; half < 16; half += 8) {
        const uint32_t m = bits >> half & 0xff;
        const auto count = static_cast<uint32_t>(__builtin_popcount(m));
        const __m256i indices = _mm256_add_epi32(_mm256_set1_epi32(int(begin + t + half)), lane);
        _mm256_maskstore_epi32(reinterpret_cast<int*>(index), first_lanes_avx2(count),
                               _mm256_permutevar8x32_epi32(indices, compress_permutation(m)));
        index += count;
      }
    }
  }
}

template <uint32_t kCount>
__attribute__((target("avx2,popcnt"))) inline void pack_group_avx2(const IndexRange* ranges, uint32_t range_count,
                                                                  const uint16_t* masks, const uint32_t* const* data,
                                                                  uint32_t* const* out_columns, uint32_t particles,
                                                                  uint32_t at) {
  for (uint32_t r = 0; r < range_count; ++r) {
    const uint32_t begin = ranges[r].begin, n = ranges[r].end - begin;
    for (uint32_t t = 0; t < n; t += 16) {
      const uint32_t bits = *masks++;
      if (bits == 0) continue;
      for (uint32_t half = 0; half < 16; half += 8) {
        const uint32_t m = bits >> half & 0xff;
        if (m == 0) continue;
        const uint32_t j = begin + t + half;
        const __m256i permutation = compress_permutation(m);
        const bool inside = j + 8 <= particles;
        const __m256i lanes = inside ? _mm256_set1_epi32(-1) : first_lanes_avx2(particles - j);
        for (uint32_t s = 0; s < kCount; ++s) {
          const __m256i v = inside ? _mm256_loadu_si256(reinterpret_cast<const __m256i*>(data[s] + j))
                                   : _mm256_maskload_epi32(reinterpret_cast<const int*>(data[s] + j), lanes);
          _mm256_storeu_si256(reinterpret_cast<__m256i*>(out_columns[s] + at), _mm256_permutevar8x32_epi32(v, permutation));
        }
        at += static_cast<uint32_t>(__builtin_popcount(m));
      }
    }
  }
}

__attribute__((target("avx2,popcnt"))) void pack_avx2(const IndexRange* ranges, uint32_t range_count,
                                                     const uint16_t* masks, const NeighborSearch::PackSource* sources,
                                                     uint32_t source_count, uint32_t particles,
                                                     uint32_t* const* columns, uint32_t at) {
  const uint32_t* data[4];
  uint32_t* out[4];
  uint32_t count = 0;
  const auto flush = [&] {
    switch (count) {
      case 1: pack_group_avx2<1>(ranges, range_count, masks, data, out, particles, at); break;
      case 2: pack_group_avx2<2>(ranges, range_count, masks, data, out, particles, at); break;
      case 3: pack_group_avx2<3>(ranges, range_count, masks, data, out, particles, at); break;
      case 4: pack_group_avx2<4>(ranges, range_count, masks, data, out, particles, at); break;
      default: break;
    }
    count = 0;
  };
  for (uint32_t s = 0; s < source_count; ++s) {
    if (!sources[s].data) continue;
    data[count] = static_cast<const uint32_t*>(sources[s].data);
    out[count++] = columns[s];
    if (count == 4) flush();
  }
  flush();
}

}  // namespace

ListKernels avx2_list_kernels(unsigned dimension) {
  const ListKernels portable = portable_list_kernels(dimension);
  return {portable.extent, portable.keys, dimension == 3 ? cell_masks_avx2<3> : cell_masks_avx2<2>, portable.decode};
}

CellKernels avx2_cell_kernels() { return {prune_avx2, index_avx2, pack_avx2}; }

}  // namespace usph::engine::nsearch
#endif
