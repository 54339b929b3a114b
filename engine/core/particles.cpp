#include "particles.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cstring>
#include <stdexcept>
#include <utility>

namespace usph::engine {

std::size_t ParticleStore::column_bytes(const FieldInfo& info, int c, uint32_t n) {
  const std::size_t words = std::size_t{n};
  switch (info.type) {
    case USPH_FIELD_VEC3: return 4 * words;
    case USPH_FIELD_FLOATS:
    case USPH_FIELD_INTS: return c == 0 ? 4 * words * info.components : 0;
    case USPH_FIELD_LIST: return c == 0 ? 4 * words * info.capacity * info.components : c == 1 ? 4 * words : 0;
    default: return c == 0 ? 4 * words : 0;
  }
}

uint32_t ParticleStore::words_per_particle(const FieldInfo& info) {
  switch (info.type) {
    case USPH_FIELD_FLOATS:
    case USPH_FIELD_INTS: return info.components;
    case USPH_FIELD_LIST: return info.capacity * info.components;
    default: return 1;
  }
}

int ParticleStore::arrays(usph_field_type type) {
  return type == USPH_FIELD_VEC3 ? 3 : type == USPH_FIELD_LIST ? 2 : 1;
}

// Float arrays of a column (f[0..n)); ints and lists keep theirs in i and w.
int ParticleStore::float_arrays(usph_field_type type) {
  switch (type) {
    case USPH_FIELD_FLOAT:
    case USPH_FIELD_FLOATS: return 1;
    case USPH_FIELD_VEC3: return 3;
    default: return 0;
  }
}

int ParticleStore::add_field(const FieldInfo& info) {
  if (int k = find(info.name); k >= 0) {
    const FieldInfo& existing = fields_[k].info;
    if (existing.type != info.type || existing.unit != info.unit)
      throw std::invalid_argument("field '" + info.name + "' declared with two different types or units (by '" +
                                  existing.owner + "' and '" + info.owner + "')");
    const bool sized = info.type == USPH_FIELD_FLOATS || info.type == USPH_FIELD_INTS || info.type == USPH_FIELD_LIST;
    if (sized && (existing.components != info.components || existing.capacity != info.capacity))
      throw std::invalid_argument("field '" + info.name + "' declared with two different sizes (by '" + existing.owner +
                                  "' and '" + info.owner + "')");
    return k;
  }
  Column& column = fields_.emplace_back();
  column.info = info;
  reserve_column(column, reserved_);
  fill_new(column, 0, size_);
  return static_cast<int>(fields_.size()) - 1;
}

int ParticleStore::find(std::string_view name) const {
  for (std::size_t k = 0; k < fields_.size(); ++k)
    if (fields_[k].info.name == name) return static_cast<int>(k);
  return -1;
}

namespace {
template <class T>
void resize_filled(std::vector<T>& values, std::size_t from, std::size_t to, T value) {
  values.resize(to);
  if (to > from) std::fill(values.begin() + static_cast<std::ptrdiff_t>(from), values.end(), value);
}
}  // namespace

// Lists start empty: their counts are 0 and their words 0 (never read beyond the count).
void ParticleStore::fill_new(Column& column, uint32_t from, uint32_t to) {
  const std::size_t words = words_per_particle(column.info);
  const usph_field_type type = column.info.type;
  if (type == USPH_FIELD_LIST) {
    resize_filled(column.w, from * words, to * words, 0u);
    resize_filled(column.i, from, to, int32_t{0});
  } else if (type == USPH_FIELD_INT || type == USPH_FIELD_INTS) {
    resize_filled(column.i, from * words, to * words, static_cast<int32_t>(column.info.initial_value));
  }
  for (int c = 0; c < float_arrays(type); ++c)
    resize_filled(column.f[c], from * words, to * words, static_cast<float>(column.info.initial_value));
}

void ParticleStore::resize(uint32_t n) {
  if (n > reserved_) reserve(std::max(n, reserved_ + reserved_ / 2));
  for (Column& column : fields_) fill_new(column, std::min(size_, n), n);
  size_ = n;
}

void ParticleStore::reserve_column(Column& column, uint32_t n) {
  const std::size_t words = std::size_t{n} * words_per_particle(column.info);
  const usph_field_type type = column.info.type;
  if (type == USPH_FIELD_LIST) {
    column.w.reserve(words);
    column.i.reserve(n);
  } else if (type == USPH_FIELD_INT || type == USPH_FIELD_INTS) {
    column.i.reserve(words);
  }
  for (int c = 0; c < float_arrays(type); ++c) column.f[c].reserve(words);
}

void ParticleStore::reserve(uint32_t n) {
  if (n <= reserved_) return;
  reserved_ = n;
  std::size_t most_words = 0;
  for (Column& column : fields_) {
    reserve_column(column, n);
    if (const uint32_t words = words_per_particle(column.info); words > 1 || column.info.type == USPH_FIELD_LIST)
      most_words = std::max(most_words, std::size_t{n} * words);
  }
  scratch_f_.reserve(n);
  scratch_i_.reserve(n);
  scratch_w_.reserve(most_words);
}

void* ParticleStore::data(int field, int c) {
  fields_.at(field).at_initial = false;
  return const_cast<void*>(std::as_const(*this).data(field, c));
}

const void* ParticleStore::data(int field, int c) const {
  const Column& column = fields_.at(field);
  switch (column.info.type) {
    case USPH_FIELD_INT:
    case USPH_FIELD_INTS: return column.i.data();
    case USPH_FIELD_LIST: return c == 0 ? static_cast<const void*>(column.w.data()) : static_cast<const void*>(column.i.data());
    default: return column.f[c].data();
  }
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
  const usph_field_type type = column.info.type;
  if (type == USPH_FIELD_LIST) {
    fill_parallel(column.w, 0u);
    fill_parallel(column.i, int32_t{0});
  } else if (type == USPH_FIELD_INT || type == USPH_FIELD_INTS) {
    fill_parallel(column.i, static_cast<int32_t>(column.info.initial_value));
  }
  for (int c = 0; c < float_arrays(type); ++c) fill_parallel(column.f[c], static_cast<float>(column.info.initial_value));
  column.at_initial = true;
}

void ParticleStore::zero(const std::vector<int>& fields) {
  for (const int field : fields) fields_.at(field).at_initial = false;
  tbb::parallel_for(tbb::blocked_range<uint32_t>(0, size_, 8192), [&](const tbb::blocked_range<uint32_t>& r) {
    for (const int field : fields) {
      Column& column = fields_[field];
      const std::size_t words = words_per_particle(column.info);
      for (int c = 0; c < float_arrays(column.info.type); ++c)
        std::fill(column.f[c].begin() + static_cast<std::ptrdiff_t>(r.begin() * words),
                  column.f[c].begin() + static_cast<std::ptrdiff_t>(r.end() * words), 0.0f);
    }
  });
}

namespace {

constexpr uint32_t kGrain = 8192;

// target[k] = source[order[k]] for every k of the order: one value per particle.
template <class T>
void gather(const std::vector<T>& source, std::vector<T>& target, std::span<const uint32_t> order) {
  target.resize(order.size());
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, order.size(), kGrain), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t k = r.begin(); k < r.end(); ++k) target[k] = source[order[k]];
  });
}

// Rows of `words` 32-bit values: gathered into the scratch, then copied back in place, so one
// scratch serves columns of any row length without reallocating. `used(k)` is how many words of
// row k carry data (a list's entries; the rest is never read).
template <class T, class Used>
void gather_rows(std::vector<T>& values, std::vector<uint32_t>& scratch, std::span<const uint32_t> order,
                 std::size_t words, Used used) {
  static_assert(sizeof(T) == sizeof(uint32_t));
  scratch.resize(order.size() * words);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, order.size(), kGrain / 8), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t k = r.begin(); k < r.end(); ++k)
      std::memcpy(scratch.data() + k * words, values.data() + order[k] * words, used(k) * sizeof(uint32_t));
  });
  values.resize(order.size() * words);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, order.size(), kGrain / 8), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t k = r.begin(); k < r.end(); ++k)
      std::memcpy(values.data() + k * words, scratch.data() + k * words, used(k) * sizeof(uint32_t));
  });
}

}  // namespace

// Single-value columns are gathered into the scratch buffer in parallel, then swapped with it:
// no copy back, so the column's storage (and its data pointer) changes.
void ParticleStore::permute_column(Column& column, std::span<const uint32_t> order) {
  const std::size_t words = words_per_particle(column.info);
  const usph_field_type type = column.info.type;
  if (type == USPH_FIELD_LIST) {
    gather(column.i, scratch_i_, order);
    column.i.swap(scratch_i_);
    const int32_t* count = column.i.data();  // already in the new order
    const std::size_t components = column.info.components;
    gather_rows(column.w, scratch_w_, order, words, [&](std::size_t k) { return std::size_t(count[k]) * components; });
    return;
  }
  if (words > 1) {
    const auto all = [words](std::size_t) { return words; };
    if (type == USPH_FIELD_INTS) gather_rows(column.i, scratch_w_, order, words, all);
    else gather_rows(column.f[0], scratch_w_, order, words, all);
    return;
  }
  if (type == USPH_FIELD_INT || type == USPH_FIELD_INTS) {
    gather(column.i, scratch_i_, order);
    column.i.swap(scratch_i_);
  }
  for (int c = 0; c < float_arrays(type); ++c) {
    gather(column.f[c], scratch_f_, order);
    column.f[c].swap(scratch_f_);
  }
}

void ParticleStore::permute(std::span<const uint32_t> order) {
  if (order.size() > size_) throw std::invalid_argument("permute: an order longer than the particle count");
  const auto kept = static_cast<uint32_t>(order.size());
  for (Column& column : fields_) {
    if (column.at_initial || column.recomputed) {  // every value the same, or overwritten before use
      if (kept < size_) fill_new(column, kept, kept);  // drops the removed particles
      continue;
    }
    permute_column(column, order);
  }
  size_ = kept;
}

void ParticleStore::set_recomputed(const std::vector<int>& fields) {
  for (Column& column : fields_) column.recomputed = false;
  for (const int field : fields) fields_.at(field).recomputed = true;
}

std::size_t ParticleStore::bytes() const {
  std::size_t total = 0;
  for (const Column& column : fields_)
    total += column.i.capacity() * sizeof(int32_t) + column.w.capacity() * sizeof(uint32_t) +
             (column.f[0].capacity() + column.f[1].capacity() + column.f[2].capacity()) * sizeof(float);
  return total + scratch_f_.capacity() * sizeof(float) + scratch_i_.capacity() * sizeof(int32_t) +
         scratch_w_.capacity() * sizeof(uint32_t);
}

}  // namespace usph::engine
