// Particle storage: structure of arrays, one array per field component, named typed fields.
#pragma once

#include <usph/abi.h>

#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace usph::engine {

struct FieldInfo {
  std::string name;
  usph_field_type type = USPH_FIELD_FLOAT;
  double initial_value = 0.0;
  std::string unit;
  std::string doc;
  std::string owner;  // "engine" or the behavior id that declared it
  uint32_t components = 1;  // FLOATS, INTS, LIST: values (words) per particle or entry
  uint32_t capacity = 1;    // LIST: entries per particle
};

class ParticleStore {
 public:
  // Adds a field, or returns the existing one of that name (the type must match).
  // Existing particles get the initial value. Throws std::invalid_argument on a type clash.
  int add_field(const FieldInfo& info);
  // Index of a field, or -1.
  int find(std::string_view name) const;
  const FieldInfo& info(int field) const { return fields_[field].info; }
  int field_count() const { return static_cast<int>(fields_.size()); }

  uint32_t size() const { return size_; }
  // Grows or shrinks; new particles get every field's initial value.
  void resize(uint32_t n);
  void reserve(uint32_t n);

  // Component c (0..2) of a vec3 field, or the data of a float (c = 0) or int field.
  // The mutable accessors count as a write (see at_initial); read through a const store.
  void* data(int field, int c = 0);
  const void* data(int field, int c = 0) const;
  float* floats(int field, int c = 0) { return static_cast<float*>(data(field, c)); }
  const float* floats(int field, int c = 0) const { return static_cast<const float*>(data(field, c)); }
  int32_t* ints(int field) { return static_cast<int32_t*>(data(field)); }
  const int32_t* ints(int field) const { return static_cast<const int32_t*>(data(field)); }

  // True while no mutable accessor has been called on the field since it was added: every
  // particle still holds the initial value (what an inactive behavior's fields and the weight
  // fields of inactive instances do). Such fields are skipped by permute, which is what makes a
  // loaded but inactive behavior cost nothing per step.
  bool at_initial(int field) const { return fields_.at(field).at_initial; }
  // Sets every particle's value of the field back to the initial value (parallel).
  void reset_to_initial(int field);
  // Sets the float fields to 0 for every particle, all in one parallel sweep over blocks of
  // particles (the accumulated fields, before a step accumulates into them).
  void zero(const std::vector<int>& fields);

  // Reorders all particles: particle i becomes the old particle order[i]. No allocation once
  // the scratch buffers have grown to the particle count. Parallel; the data pointers of the
  // fields change (take them again after a permute). Columns marked recomputed are left as
  // they are: their values are overwritten before anything reads them again.
  void permute(std::span<const uint32_t> order);
  // Marks the columns every step zeroes and accumulates anew (set_recomputed replaces the set).
  void set_recomputed(const std::vector<int>& fields);

  // Bytes held by particle data (for the stats).
  std::size_t bytes() const;

 private:
  struct Column {
    FieldInfo info;
    std::vector<float> f[3];
    std::vector<int32_t> i;
    bool at_initial = true;
    bool recomputed = false;  // zeroed and accumulated anew every step: a re-sort need not move it
  };
  static int components(usph_field_type type) { return type == USPH_FIELD_VEC3 ? 3 : 1; }
  void fill_new(Column& column, uint32_t from, uint32_t to);

  std::vector<Column> fields_;
  uint32_t size_ = 0;
  std::vector<float> scratch_f_;
  std::vector<int32_t> scratch_i_;
};

}  // namespace usph::engine
