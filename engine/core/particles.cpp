#include "particles.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <stdexcept>

namespace usph::engine {

int ParticleStore::add_field(const FieldInfo& info) {
  if (int k = find(info.name); k >= 0) {
    if (fields_[k].info.type != info.type || fields_[k].info.unit != info.unit)
      throw std::invalid_argument("field '" + info.name + "' declared with two different types or units (by '" +
                                  fields_[k].info.owner + "' and '" + info.owner + "')");
    return k;
  }
  Column& column = fields_.emplace_back();
  column.info = info;
  fill_new(column, 0, size_);
  return static_cast<int>(fields_.size()) - 1;
}

int ParticleStore::find(std::string_view name) const {
  for (std::size_t k = 0; k < fields_.size(); ++k)
    if (fields_[k].info.name == name) return static_cast<int>(k);
  return -1;
}

void ParticleStore::fill_new(Column& column, uint32_t from, uint32_t to) {
  if (column.info.type == USPH_FIELD_INT) {
    column.i.resize(to);
    std::fill(column.i.begin() + from, column.i.end(), static_cast<int32_t>(column.info.initial_value));
    return;
  }
  for (int c = 0; c < components(column.info.type); ++c) {
    column.f[c].resize(to);
    std::fill(column.f[c].begin() + from, column.f[c].end(), static_cast<float>(column.info.initial_value));
  }
}

void ParticleStore::resize(uint32_t n) {
  for (Column& column : fields_) fill_new(column, std::min(size_, n), n);
  size_ = n;
}

void ParticleStore::reserve(uint32_t n) {
  for (Column& column : fields_) {
    column.i.reserve(column.info.type == USPH_FIELD_INT ? n : 0);
    for (int c = 0; c < components(column.info.type) && column.info.type != USPH_FIELD_INT; ++c)
      column.f[c].reserve(n);
  }
  scratch_f_.reserve(n);
  scratch_i_.reserve(n);
}

void* ParticleStore::data(int field, int c) {
  Column& column = fields_.at(field);
  column.at_initial = false;
  return column.info.type == USPH_FIELD_INT ? static_cast<void*>(column.i.data())
                                            : static_cast<void*>(column.f[c].data());
}

const void* ParticleStore::data(int field, int c) const {
  const Column& column = fields_.at(field);
  return column.info.type == USPH_FIELD_INT ? static_cast<const void*>(column.i.data())
                                            : static_cast<const void*>(column.f[c].data());
}

namespace {
template <class T>
void fill_parallel(std::vector<T>& values, T value) {
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, values.size(), 16384), [&](const tbb::blocked_range<std::size_t>& r) {
    std::fill(values.begin() + static_cast<std::ptrdiff_t>(r.begin()), values.begin() + static_cast<std::ptrdiff_t>(r.end()), value);
  });
}
}  // namespace

void ParticleStore::reset_to_initial(int field) {
  Column& column = fields_.at(field);
  if (column.at_initial) return;
  if (column.info.type == USPH_FIELD_INT)
    fill_parallel(column.i, static_cast<int32_t>(column.info.initial_value));
  else
    for (int c = 0; c < components(column.info.type); ++c)
      fill_parallel(column.f[c], static_cast<float>(column.info.initial_value));
  column.at_initial = true;
}

void ParticleStore::zero(const std::vector<int>& fields) {
  for (const int field : fields) fields_.at(field).at_initial = false;
  tbb::parallel_for(tbb::blocked_range<uint32_t>(0, size_, 8192), [&](const tbb::blocked_range<uint32_t>& r) {
    for (const int field : fields) {
      Column& column = fields_[field];
      for (int c = 0; c < components(column.info.type); ++c)
        std::fill(column.f[c].begin() + r.begin(), column.f[c].begin() + r.end(), 0.0f);
    }
  });
}

// Each column is gathered into the scratch buffer in parallel, then swapped with it: no copy
// back, so the column's storage (and its data pointer) changes.
void ParticleStore::permute(std::span<const uint32_t> order) {
  scratch_f_.resize(size_);
  scratch_i_.resize(size_);
  constexpr uint32_t kGrain = 8192;
  const auto gather = [&](const auto& source, auto& target) {
    tbb::parallel_for(tbb::blocked_range<uint32_t>(0, size_, kGrain), [&](const tbb::blocked_range<uint32_t>& r) {
      for (uint32_t k = r.begin(); k < r.end(); ++k) target[k] = source[order[k]];
    });
  };
  for (Column& column : fields_) {
    if (column.at_initial || column.recomputed) continue;  // every value the same, or overwritten before use
    if (column.info.type == USPH_FIELD_INT) {
      gather(column.i, scratch_i_);
      column.i.swap(scratch_i_);
      continue;
    }
    for (int c = 0; c < components(column.info.type); ++c) {
      gather(column.f[c], scratch_f_);
      column.f[c].swap(scratch_f_);
    }
  }
}

void ParticleStore::set_recomputed(const std::vector<int>& fields) {
  for (Column& column : fields_) column.recomputed = false;
  for (const int field : fields) fields_.at(field).recomputed = true;
}

std::size_t ParticleStore::bytes() const {
  std::size_t total = 0;
  for (const Column& column : fields_)
    total += column.i.capacity() * sizeof(int32_t) +
             (column.f[0].capacity() + column.f[1].capacity() + column.f[2].capacity()) * sizeof(float);
  return total + scratch_f_.capacity() * sizeof(float) + scratch_i_.capacity() * sizeof(int32_t);
}

}  // namespace usph::engine
