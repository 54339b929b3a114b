// The neighbor search's portable kernels (neighbor_kernels.hpp): plain C++, for any processor,
// and the reference the vector paths give the same results as.
#include "neighbor_kernels.hpp"

namespace usph::engine::nsearch {
namespace {

template <unsigned Dim>
void cell_masks_portable(const CellJob& job, const CandidateBuffers& b, float r2, uint32_t* counts) {
  gather_portable(job, b);
  const uint32_t padded = round_up(job.candidates, kSimdWidth), words = mask_words(job.candidates);
  const PositionArrays& p = job.positions;
  uint64_t* masks = job.masks;
  for (uint32_t i = 0, self = self_position(job); i < job.count; ++i, ++self, masks += words) {
    const uint32_t q = job.first + i;
    const float qx = p.x[q], qy = p.y[q], qz = Dim == 3 ? p.z[q] : 0.0f;
    uint32_t count = 0;
    for (uint32_t base = 0; base < padded; base += 64) {
      uint64_t word = 0;
      for (uint32_t k = base, end = std::min(padded, base + 64); k < end; ++k) {
        const float dx = b.x[k] - qx, dy = b.y[k] - qy;
        float d2 = std::fma(dy, dy, dx * dx);
        if constexpr (Dim == 3) {
          const float dz = b.z[k] - qz;
          d2 = std::fma(dz, dz, d2);
        }
        word |= uint64_t{d2 < r2} << (k - base);
      }
      count += store_mask_word(masks, base, word, self);
    }
    counts[i] = count;
  }
}

void decode_portable(const CellJob& job, const CandidateBuffers& b, const uint32_t* offsets,
                     uint32_t* indices) {
  uint32_t* index = b.index;
  for (uint32_t r = 0; r < job.range_count; ++r)
    for (uint32_t j = job.ranges[r].begin; j < job.ranges[r].end; ++j) *index++ = j;
  const uint32_t words = mask_words(job.candidates);
  const uint64_t* masks = job.masks;
  for (uint32_t i = 0; i < job.count; ++i, masks += words) {
    uint32_t* out = indices + offsets[i];
    for (uint32_t w = 0; w < words; ++w)
      for (uint64_t bits = masks[w]; bits != 0; bits &= bits - 1)
        *out++ = b.index[w * 64 + static_cast<uint32_t>(std::countr_zero(bits))];
  }
}

void index_portable(const IndexRange* ranges, uint32_t range_count, const uint16_t* masks, uint32_t* index) {
  for (uint32_t r = 0; r < range_count; ++r)
    for (uint32_t t = 0, n = ranges[r].end - ranges[r].begin; t < n; t += 16)
      for (uint32_t bits = *masks++; bits != 0; bits &= bits - 1)
        *index++ = ranges[r].begin + t + static_cast<uint32_t>(std::countr_zero(bits));
}

uint32_t prune_portable(const PositionArrays& p, const IndexRange* ranges, uint32_t range_count, uint32_t first,
                        uint32_t end, float r2, uint16_t* masks, const float* box_shift) {
  const CellBounds box = shifted(cell_box(p, first, end), box_shift);
  uint32_t kept = 0;
  for (uint32_t r = 0; r < range_count; ++r) {
    const uint32_t begin = ranges[r].begin, n = ranges[r].end - begin;
    for (uint32_t t = 0; t < n; t += 16) {
      uint32_t bits = 0;
      for (uint32_t k = 0; k < 16 && t + k < n; ++k) {
        const uint32_t j = begin + t + k;
        float d2 = axis_gap(p.x[j], box.lo[0], box.hi[0]) + axis_gap(p.y[j], box.lo[1], box.hi[1]);
        if (p.z) d2 += axis_gap(p.z[j], box.lo[2], box.hi[2]);
        bits |= uint32_t{d2 < r2} << k;
      }
      *masks++ = static_cast<uint16_t>(bits);
      kept += static_cast<uint32_t>(std::popcount(bits));
    }
  }
  return kept;
}

void pack_portable(const IndexRange* ranges, uint32_t range_count, const uint16_t* masks,
                   const NeighborSearch::PackSource* sources, uint32_t source_count, uint32_t /*particles*/,
                   uint32_t* const* columns, uint32_t at) {
  for (uint32_t r = 0; r < range_count; ++r) {
    const uint32_t begin = ranges[r].begin, n = ranges[r].end - begin;
    for (uint32_t t = 0; t < n; t += 16) {
      for (uint32_t bits = *masks++; bits != 0; bits &= bits - 1) {
        const uint32_t j = begin + t + static_cast<uint32_t>(std::countr_zero(bits));
        for (uint32_t s = 0; s < source_count; ++s)
          columns[s][at] = sources[s].data ? static_cast<const uint32_t*>(sources[s].data)[j] : sources[s].value;
        ++at;
      }
    }
  }
}

}  // namespace

ListKernels portable_list_kernels(unsigned dimension) {
  return {extent_portable, keys_portable, dimension == 3 ? cell_masks_portable<3> : cell_masks_portable<2>,
          decode_portable};
}

CellKernels portable_cell_kernels() { return {prune_portable, index_portable, pack_portable}; }

}  // namespace usph::engine::nsearch
