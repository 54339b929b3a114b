// Particle storage: structure of arrays, one array per field component, named typed fields.
// Multi-value state (FLOATS, INTS, LIST) is one array per field, particle after particle, as the
// plugins see it (abi.h); a LIST field has a second array with each particle's entry count.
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
  bool transient = false;   // ABI 1.5: a step's scratch, not moved, saved or shown (USPH_FIELD_TRANSIENT)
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
  // Grows or shrinks; new particles get every field's initial value. Growing past the reserved
  // count reserves half as much again, so particles appended a few at a time (emitters) do not
  // reallocate every step.
  void resize(uint32_t n);
  void reserve(uint32_t n);
  uint32_t reserved() const { return reserved_; }

  // Component c (0..2) of a vec3 field, or the data of a float (c = 0) or int field. FLOATS and
  // INTS: data(field, 0) is the particle-major array. LIST: data(field, 0) the particle-major
  // entry words (uint32), data(field, 1) the int32 entry counts.
  // The mutable accessors count as a write (see at_initial); read through a const store.
  void* data(int field, int c = 0);
  const void* data(int field, int c = 0) const;
  float* floats(int field, int c = 0) { return static_cast<float*>(data(field, c)); }
  const float* floats(int field, int c = 0) const { return static_cast<const float*>(data(field, c)); }
  int32_t* ints(int field) { return static_cast<int32_t*>(data(field)); }
  const int32_t* ints(int field) const { return static_cast<const int32_t*>(data(field)); }
  uint32_t* list_words(int field) { return static_cast<uint32_t*>(data(field, 0)); }
  const uint32_t* list_words(int field) const { return static_cast<const uint32_t*>(data(field, 0)); }
  int32_t* list_counts(int field) { return static_cast<int32_t*>(data(field, 1)); }
  const int32_t* list_counts(int field) const { return static_cast<const int32_t*>(data(field, 1)); }
  // 32-bit words each particle holds in data(field, 0): 1 (float, int, each vec3 component),
  // components (FLOATS, INTS), capacity * components (LIST).
  uint32_t words_per_particle(int field) const { return words_per_particle(fields_.at(field).info); }
  static uint32_t words_per_particle(const FieldInfo& info);
  // Arrays a field has: 3 for vec3, 2 for lists (words, counts), 1 otherwise.
  static int arrays(usph_field_type type);
  // Bytes of array c of a field of n particles (see usph_field_type); 0 for arrays it has not.
  static std::size_t column_bytes(const FieldInfo& info, int c, uint32_t n);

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

  // Reorders all particles: particle i becomes the old particle order[i]. An order shorter than
  // size() keeps order.size() particles: the others are removed (their list entries with them).
  // No allocation once the scratch buffers have grown to the particle count. Parallel; the data
  // pointers of the fields change (take them again after a permute). Columns marked recomputed
  // are left as they are: their values are overwritten before anything reads them again.
  void permute(std::span<const uint32_t> order);
  // Marks the columns every step zeroes and accumulates anew (set_recomputed replaces the set).
  void set_recomputed(const std::vector<int>& fields);

  // Bytes held by particle data (for the stats).
  std::size_t bytes() const;

 private:
  // float, vec3, floats: f (vec3: one array per component); int, ints: i; list: w (entry
  // words) and i (counts).
  struct Column {
    FieldInfo info;
    std::vector<float> f[3];
    std::vector<int32_t> i;
    std::vector<uint32_t> w;
    bool at_initial = true;
    bool recomputed = false;  // zeroed and accumulated anew every step: a re-sort need not move it
  };
  static int float_arrays(usph_field_type type);
  void fill_new(Column& column, uint32_t from, uint32_t to);
  void reserve_column(Column& column, uint32_t n);
  void permute_column(Column& column, std::span<const uint32_t> order);

  std::vector<Column> fields_;
  uint32_t size_ = 0;
  uint32_t reserved_ = 0;
  std::vector<float> scratch_f_;
  std::vector<int32_t> scratch_i_;
  std::vector<uint32_t> scratch_w_;  // rows of multi-word columns, copied back after the gather
};

}  // namespace usph::engine
