// usph C++ plugin layer — header only, compiled into the plugin, never across the ABI.
//
// A behavior is a few functions and one declaration:
//
//   static void apply(const usph::Pass& pass) {
//     const auto g = pass.vec3_property("acceleration");
//     auto acceleration = pass.write_vec3(USPH_FIELD_ACCELERATION);
//     for (uint32_t i = pass.begin(); i < pass.end(); ++i)
//       acceleration.add(i, pass.weight(i) * g[i]);
//   }
//
//   static usph::Behavior declare() {
//     usph::Behavior b("gravity", "1.0.0", "Uniform gravitational acceleration.");
//     b.vec3("acceleration", {0, -9.81, 0}).range(-1e3, 1e3).unit("m/s^2").doc("g");
//     b.pass("apply", USPH_PASS_PARTICLE, USPH_STAGE_FORCE)
//         .accumulates(USPH_FIELD_ACCELERATION).run<apply>();
//     return b;
//   }
//   USPH_PLUGIN("gravity", "1.0.0", "Gravity.", declare)
//
// Exceptions thrown by a pass become USPH_ERROR with the exception's message; the engine names
// the plugin, behavior and pass when it reports them. View lookups by name happen once per
// batch, never per particle.
#pragma once

#include <usph/abi.h>
#include <usph/kernels.hpp>
#include <usph/standard_names.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <bit>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <deque>
#include <initializer_list>
#include <limits>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

namespace usph {

// ---- small value types ---------------------------------------------------------------------

struct Vec3 {
  float x = 0, y = 0, z = 0;
  constexpr Vec3() = default;
  constexpr Vec3(float x_, float y_, float z_) : x(x_), y(y_), z(z_) {}
  constexpr Vec3 operator+(Vec3 o) const { return {x + o.x, y + o.y, z + o.z}; }
  constexpr Vec3 operator-(Vec3 o) const { return {x - o.x, y - o.y, z - o.z}; }
  constexpr Vec3 operator*(float s) const { return {x * s, y * s, z * s}; }
  constexpr Vec3& operator+=(Vec3 o) { x += o.x; y += o.y; z += o.z; return *this; }
  constexpr Vec3& operator-=(Vec3 o) { x -= o.x; y -= o.y; z -= o.z; return *this; }
  constexpr float dot(Vec3 o) const { return x * o.x + y * o.y + z * o.z; }
  constexpr float squared_norm() const { return dot(*this); }
  float norm() const { return std::sqrt(squared_norm()); }
};
constexpr Vec3 operator*(float s, Vec3 v) { return v * s; }

// ---- field views: raw arrays, indexed by particle -------------------------------------------

template <class T>
struct ReadView {
  const T* data = nullptr;
  T operator[](uint32_t i) const { return data[i]; }
};

template <class T>
struct WriteView {
  T* data = nullptr;
  T& operator[](uint32_t i) const { return data[i]; }
};

struct Vec3ReadView {
  const float* x = nullptr;
  const float* y = nullptr;
  const float* z = nullptr;
  Vec3 operator[](uint32_t i) const { return {x[i], y[i], z[i]}; }
};

struct Vec3WriteView {
  float* x = nullptr;
  float* y = nullptr;
  float* z = nullptr;
  Vec3 operator[](uint32_t i) const { return {x[i], y[i], z[i]}; }
  void set(uint32_t i, Vec3 v) const { x[i] = v.x; y[i] = v.y; z[i] = v.z; }
  void add(uint32_t i, Vec3 v) const { x[i] += v.x; y[i] += v.y; z[i] += v.z; }
};

// ---- per-particle state (ABI 1.1): floats, ints and list fields ------------------------------

// FLOATS and INTS fields: a row of `components` values per particle.
template <class T>
struct RowsView {
  T* data = nullptr;
  uint32_t components = 0;
  T* operator[](uint32_t i) const { return data + std::size_t(i) * components; }
};

// LIST fields: up to `capacity` entries of `components` 32-bit words per particle (store floats
// with std::bit_cast). Entries past count(i) hold nothing meaningful.
template <class Word, class Count>
struct ListViewOf {
  Word* words = nullptr;
  Count* counts = nullptr;
  uint32_t components = 0;
  uint32_t capacity = 0;
  uint32_t count(uint32_t i) const { return static_cast<uint32_t>(counts[i]); }
  Word* entry(uint32_t i, uint32_t k) const { return words + (std::size_t(i) * capacity + k) * components; }
  float entry_float(uint32_t i, uint32_t k, uint32_t c) const { return std::bit_cast<float>(uint32_t(entry(i, k)[c])); }
};
using ListReadView = ListViewOf<const uint32_t, const int32_t>;
// The writing pass's view: clear() then append() entries.
struct ListWriteView : ListViewOf<uint32_t, int32_t> {
  void clear(uint32_t i) const { counts[i] = 0; }
  bool full(uint32_t i) const { return count(i) >= capacity; }
  // The words of a new last entry of particle i, to fill. Throws when the list is full.
  uint32_t* append(uint32_t i) const {
    if (full(i)) throw std::length_error("list field full: more than its capacity of entries for one particle");
    return entry(i, static_cast<uint32_t>(counts[i]++));
  }
};

// Counter-based randomness: the same (seed, id, step, stream) gives the same number on any
// thread, in any batch, after any re-sort or resume. splitmix64 (Steele, Lea & Flood 2014) of
// the four mixed in turn.
inline uint64_t splitmix64(uint64_t x) {
  x += 0x9e3779b97f4a7c15ull;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}
// Uniform in [0, 1): the top 24 bits, so every value is an exact float below 1.
inline float uniform_random(uint64_t seed, uint32_t id, uint64_t step, uint32_t stream = 0) {
  const uint64_t h = splitmix64(splitmix64(splitmix64(seed) ^ id) ^ step) ^ (uint64_t(stream) << 32);
  return static_cast<float>(splitmix64(h) >> 40) * 0x1.0p-24f;
}

// A blended property: one value for every particle (stride 0) or one per particle (stride 1).
template <class T>
struct PropertyView {
  const T* data = nullptr;
  uint32_t stride = 0;
  T operator[](uint32_t i) const { return data[i * stride]; }
  bool uniform() const { return stride == 0; }
};

struct Vec3PropertyView {
  const float* data = nullptr;
  uint32_t stride = 0;
  Vec3 operator[](uint32_t i) const {
    const float* v = data + 3u * i * stride;
    return {v[0], v[1], v[2]};
  }
  bool uniform() const { return stride == 0; }
};

// One cell of a cell batch: its particles and its candidate slots.
struct Cell {
  uint32_t begin, end;                      // particles [begin, end)
  uint32_t candidate_begin, candidate_end;  // slots; the count is a multiple of USPH_CANDIDATE_PADDING
};

// Thrown by a pass to report a failure; any std::exception works the same way.
struct PassError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// ---- what a pass function receives ------------------------------------------------------------

class Pass {
 public:
  Pass(const usph_pass_context& context, const usph_batch* batch) : ctx_(context), batch_(batch) {}

  uint32_t begin() const { return batch_ ? batch_->begin : 0; }
  uint32_t end() const { return batch_ ? batch_->end : 0; }
  uint32_t dimension() const { return ctx_.dimension; }
  uint32_t particle_count() const { return ctx_.particle_count; }
  double time() const { return ctx_.time; }
  float dt() const { return static_cast<float>(ctx_.dt); }
  float support_radius() const { return ctx_.support_radius; }
  float particle_spacing() const { return ctx_.particle_spacing; }
  usph_kernel_type kernel_type() const { return static_cast<usph_kernel_type>(ctx_.kernel); }
  const usph_pass_context& context() const { return ctx_; }
  const usph_batch* batch() const { return batch_; }

  float weight(uint32_t i) const { return ctx_.weight[i * ctx_.weight_stride]; }
  PropertyView<float> weights() const { return {ctx_.weight, ctx_.weight_stride}; }

  // Neighbor passes: the neighbors of particle i (self excluded).
  std::span<const uint32_t> neighbors(uint32_t i) const {
    const uint32_t* offsets = batch_->neighbor_offsets;
    return {batch_->neighbor_indices + offsets[i], offsets[i + 1] - offsets[i]};
  }
  // Neighbor passes declared cell_batches(): the batch's cells, or 0 when the batch came with
  // neighbor lists instead (then use neighbors(i)). See usph_batch in usph/abi.h.
  uint32_t cell_count() const {
    return batch_ && batch_->struct_size >= offsetof(usph_batch, candidate_weight) + sizeof(const float*)
               ? batch_->cell_count
               : 0;
  }
  Cell cell(uint32_t c) const {
    return {batch_->cell_begin[c], batch_->cell_begin[c + 1], batch_->candidate_begin[c],
            batch_->candidate_begin[c + 1]};
  }
  // Particle index of each candidate slot, and the behavior's weight on it (0 on padding).
  const uint32_t* candidate_indices() const { return batch_->candidate_index; }
  const float* candidate_weights() const { return batch_->candidate_weight; }
  // Values of a field the pass reads from neighbors, packed by candidate slot.
  const float* candidates(const char* name) const {
    return static_cast<const float*>(candidate_field(name, USPH_FIELD_FLOAT).data[0]);
  }
  const int32_t* candidates_int(const char* name) const {
    return static_cast<const int32_t*>(candidate_field(name, USPH_FIELD_INT).data[0]);
  }
  Vec3ReadView candidates_vec3(const char* name) const {
    const auto& f = candidate_field(name, USPH_FIELD_VEC3);
    return {static_cast<const float*>(f.data[0]), static_cast<const float*>(f.data[1]),
            static_cast<const float*>(f.data[2])};
  }

  // Passes on weight transitions (on_weight_rise / on_weight_fall): what happened to particle i
  // since the previous step, USPH_TRANSITION_ROSE, _FELL or _NONE (a batch holds particles of
  // every kind: test each one).
  uint32_t transition(uint32_t i) const {
    return has_1_1() && ctx_.transition ? ctx_.transition[i] : USPH_TRANSITION_NONE;
  }
  bool rose(uint32_t i) const { return transition(i) == USPH_TRANSITION_ROSE; }
  bool fell(uint32_t i) const { return transition(i) == USPH_TRANSITION_FELL; }
  // The index of the particle set named `name` (set_names below), or -1. In an emit call,
  // weight(s) is the behavior instance's weight on set s.
  int32_t find_set(const char* name) const {
    for (uint32_t s = 0; s < set_count(); ++s)
      if (std::strcmp(set_name(s), name) == 0) return static_cast<int32_t>(s);
    return -1;
  }

  // ---- ABI 1.1: the step, the scene's seed, ids, particle sets, per-particle state --------
  // (each reads the host's 1.1 members only when it wrote them; an older host throws)
  uint64_t step() const { return host_1_1().step; }
  uint64_t seed() const { return host_1_1().seed; }
  // A uniform random number in [0, 1) for particle `id` at this step (stream: independent draws).
  float random(uint32_t id, uint32_t stream = 0) const { return uniform_random(seed(), id, step(), stream); }
  // The current index of the particle of id `id` (ids are stable, indices change at every
  // step's re-sort), or USPH_NO_PARTICLE when no particle has it (any more).
  uint32_t index_of(uint32_t id) const {
    const usph_pass_context& c = host_1_1();
    return id < c.id_count ? c.index_of_id[id] : USPH_NO_PARTICLE;
  }
  uint32_t set_count() const { return host_1_1().set_count; }
  const char* set_name(uint32_t set) const { return host_1_1().set_names[set]; }

  RowsView<const float> read_floats(const char* name) const { return rows<const float>(name, USPH_FIELD_FLOATS, false); }
  RowsView<float> write_floats(const char* name) const { return rows<float>(name, USPH_FIELD_FLOATS, true); }
  RowsView<const int32_t> read_ints(const char* name) const { return rows<const int32_t>(name, USPH_FIELD_INTS, false); }
  RowsView<int32_t> write_ints(const char* name) const { return rows<int32_t>(name, USPH_FIELD_INTS, true); }
  ListReadView read_list(const char* name) const {
    const auto& f = find_field(name, USPH_FIELD_LIST, false);
    const usph_field_extra& e = extra_of(f);
    return {static_cast<const uint32_t*>(f.data[0]), static_cast<const int32_t*>(f.data[1]), e.components, e.capacity};
  }
  ListWriteView write_list(const char* name) const {
    const auto& f = find_field(name, USPH_FIELD_LIST, true);
    const usph_field_extra& e = extra_of(f);
    ListWriteView v;
    v.words = static_cast<uint32_t*>(f.data[0]);
    v.counts = static_cast<int32_t*>(f.data[1]);
    v.components = e.components;
    v.capacity = e.capacity;
    return v;
  }

  // 1.1, fields declared reads_previous_writes(): every particle's value before the pass's
  // group began (in an iteration, before this round's run of it); write() the new ones.
  ReadView<float> read_previous(const char* name) const {
    return {static_cast<const float*>(previous_data(name, USPH_FIELD_FLOAT)[0])};
  }
  Vec3ReadView read_previous_vec3(const char* name) const {
    const void* const* d = previous_data(name, USPH_FIELD_VEC3);
    return {static_cast<const float*>(d[0]), static_cast<const float*>(d[1]), static_cast<const float*>(d[2])};
  }
  // 1.1, passes of an iteration: the round (from 1), and the batch's zeroed reduction doubles
  // (the iteration's reduction_count) to add into; NULL for other passes, or from a 1.0 host.
  uint32_t round() const { return USPH_HAS_MEMBER(&ctx_, usph_pass_context, round) ? ctx_.round : 0; }
  double* iteration_reduction() const {
    return batch_ && USPH_HAS_MEMBER(batch_, usph_batch, reduction) ? batch_->reduction : nullptr;
  }

  // Cluster passes: the members of this batch's cluster (with a reduction: of this chunk of it).
  std::span<const uint32_t> members() const { return {batch_->members, batch_->member_count}; }
  int32_t cluster_id() const { return batch_->cluster_id; }
  // Cluster passes with reduction(): in `reduce`, this chunk's zeroed doubles to add into; in
  // `update` and `run`, the sum over the whole cluster (read it only). Empty from a 1.0 host.
  std::span<double> reduction() const {
    if (!batch_ || !USPH_HAS_MEMBER(batch_, usph_batch, reduction) || !batch_->reduction) return {};
    return {batch_->reduction, reduction_count_};
  }
  // Cluster passes with cluster_state(): the cluster's state, writable in `update` only.
  std::span<double> cluster_state() const {
    if (!batch_ || !USPH_HAS_MEMBER(batch_, usph_batch, cluster_state) || !batch_->cluster_state) return {};
    return {batch_->cluster_state, cluster_state_count_};
  }
  // Set by the cluster trampolines from the pass's declaration (the batch does not carry counts).
  void set_cluster_counts(uint32_t reduction, uint32_t state) { reduction_count_ = reduction, cluster_state_count_ = state; }

  ReadView<float> read(const char* name) const { return {float_data(name, false)}; }
  WriteView<float> write(const char* name) const { return {float_data(name, true)}; }
  ReadView<int32_t> read_int(const char* name) const {
    return {static_cast<const int32_t*>(find_field(name, USPH_FIELD_INT, false).data[0])};
  }
  WriteView<int32_t> write_int(const char* name) const {
    return {static_cast<int32_t*>(find_field(name, USPH_FIELD_INT, true).data[0])};
  }
  Vec3ReadView read_vec3(const char* name) const {
    const auto& f = find_field(name, USPH_FIELD_VEC3, false);
    return {static_cast<const float*>(f.data[0]), static_cast<const float*>(f.data[1]),
            static_cast<const float*>(f.data[2])};
  }
  Vec3WriteView write_vec3(const char* name) const {
    const auto& f = find_field(name, USPH_FIELD_VEC3, true);
    return {static_cast<float*>(f.data[0]), static_cast<float*>(f.data[1]),
            static_cast<float*>(f.data[2])};
  }

  PropertyView<float> scalar_property(const char* name) const {
    const auto& p = find_property(name, USPH_PROP_SCALAR);
    return {static_cast<const float*>(p.data), p.stride};
  }
  Vec3PropertyView vec3_property(const char* name) const {
    const auto& p = find_property(name, USPH_PROP_VEC3);
    return {static_cast<const float*>(p.data), p.stride};
  }
  // int, bool (0/1) and enum (index of the choice) properties.
  PropertyView<int32_t> int_property(const char* name) const {
    const auto& p = find_property(name, 0);
    if (p.type != USPH_PROP_INT && p.type != USPH_PROP_BOOL && p.type != USPH_PROP_ENUM)
      throw PassError(std::string("property '") + name + "' is not an int, bool or enum");
    return {static_cast<const int32_t*>(p.data), p.stride};
  }
  PropertyView<const char*> string_property(const char* name) const {
    const auto& p = find_property(name, USPH_PROP_STRING);
    return {static_cast<const char* const*>(p.data), p.stride};
  }

 private:
  bool has_1_1() const { return USPH_HAS_MEMBER(&ctx_, usph_pass_context, set_count); }
  const usph_pass_context& host_1_1() const {
    if (!USPH_HAS_MEMBER(&ctx_, usph_pass_context, set_count))
      throw PassError("the host is older than ABI 1.1: no step, seed, ids or per-particle state");
    return ctx_;
  }
  const usph_field_extra& extra_of(const usph_field_view& f) const {
    if (!USPH_HAS_MEMBER(&ctx_, usph_pass_context, field_extras) || !ctx_.field_extras)
      throw PassError("the host is older than ABI 1.1: no per-particle state fields");
    return ctx_.field_extras[&f - ctx_.fields];
  }
  template <class T>
  RowsView<T> rows(const char* name, uint32_t type, bool writable) const {
    const auto& f = find_field(name, type, writable);
    return {static_cast<T*>(f.data[0]), extra_of(f).components};
  }
  const usph_field_view& find_field(const char* name, uint32_t type, bool writable) const {
    for (uint32_t k = 0; k < ctx_.field_count; ++k) {
      const usph_field_view& f = ctx_.fields[k];
      if (f.name[0] != name[0] || std::strcmp(f.name, name) != 0) continue;
      if (f.type != type) throw PassError(std::string("field '") + name + "' has another type");
      if (writable && f.access != USPH_WRITE && f.access != USPH_ACCUMULATE && f.access != USPH_READ_PREVIOUS_WRITE)
        throw PassError(std::string("field '") + name + "' is declared read-only by this pass");
      return f;
    }
    throw PassError(std::string("field '") + name + "' is not declared by this pass");
  }
  const void* const* previous_data(const char* name, uint32_t type) const {
    const usph_field_view& f = find_field(name, type, false);
    const bool has = USPH_HAS_MEMBER(&ctx_, usph_pass_context, field_extras) && ctx_.field_extras &&
                     f.access == USPH_READ_PREVIOUS_WRITE;
    if (!has) throw PassError(std::string("field '") + name + "' has no previous values (declare it reads_previous_writes())");
    return ctx_.field_extras[&f - ctx_.fields].previous;
  }
  const usph_field_view& candidate_field(const char* name, uint32_t type) const {
    const usph_field_view& f = find_field(name, type, false);
    const usph_field_view& packed = batch_->candidate_fields[&f - ctx_.fields];
    if (cell_count() == 0 || !packed.data[0])
      throw PassError(std::string("field '") + name +
                      "' has no packed candidates (declare it read_neighbors or reads_previous_writes, and cell_batches())");
    return packed;
  }
  float* float_data(const char* name, bool writable) const {
    return static_cast<float*>(find_field(name, USPH_FIELD_FLOAT, writable).data[0]);
  }
  const usph_property_view& find_property(const char* name, uint32_t type) const {
    for (uint32_t k = 0; k < ctx_.property_count; ++k) {
      const usph_property_view& p = ctx_.properties[k];
      if (p.name[0] != name[0] || std::strcmp(p.name, name) != 0) continue;
      if (type != 0 && p.type != type)
        throw PassError(std::string("property '") + name + "' has another type");
      return p;
    }
    throw PassError(std::string("property '") + name + "' is not declared by this behavior");
  }

  const usph_pass_context& ctx_;
  const usph_batch* batch_;
  uint32_t reduction_count_ = 0;
  uint32_t cluster_state_count_ = 0;
};

// The scene's lattice constants — usph::laminar_factor() and usph::lattice_sums()
// (usph/kernels.hpp) for its kernel, dimension, spacing and support radius — computed once per
// setting, not per batch. The memo obeys the threading contract: a pure function of what every
// call's context holds alike, shared by all threads (no thread_local), each entry written once
// and published with a release store, so a batch gets the bits computing afresh would give.
struct LatticeConstants {
  float laminar_factor;
  LatticeSums sums;
};

namespace detail {

struct LatticeMemo {
  struct Entry {
    std::atomic<uint32_t> state{0};  // 0 free, 1 being written, 2 ready
    usph_kernel_type kernel = USPH_KERNEL_CUBIC_SPLINE;
    unsigned dimension = 0;
    float spacing = 0, h = 0;
    LatticeConstants constants{};
  };
  Entry entries[16];
};

}  // namespace detail

inline LatticeConstants lattice_constants(const Pass& pass) {
  static detail::LatticeMemo memo;
  const auto kernel = pass.kernel_type();
  const unsigned d = pass.dimension();
  const float s = pass.particle_spacing(), h = pass.support_radius();
  const auto compute = [&] { return LatticeConstants{laminar_factor(kernel, d, s, h), lattice_sums(kernel, d, s, h)}; };
  for (detail::LatticeMemo::Entry& e : memo.entries) {
    uint32_t state = e.state.load(std::memory_order_acquire);
    if (state == 2) {
      if (e.kernel == kernel && e.dimension == d && e.spacing == s && e.h == h) return e.constants;
      continue;
    }
    if (state == 0 && e.state.compare_exchange_strong(state, 1, std::memory_order_acquire)) {
      e.kernel = kernel, e.dimension = d, e.spacing = s, e.h = h;
      e.constants = compute();
      e.state.store(2, std::memory_order_release);
      return e.constants;
    }
  }
  return compute();  // every entry taken (or being written): compute afresh
}

inline float laminar_factor(const Pass& pass) { return lattice_constants(pass).laminar_factor; }

// ---- the largest property value over the active particles, for time-step bounds --------------

// The largest value of a blended property over the particles the behavior is on (weight > 0) —
// what a time-step bound needs from a wave speed or a viscosity. A uniform property needs no loop;
// an absent one is 0.
inline float largest_over_active(const Pass& pass, PropertyView<float> prop) {
  if (!prop.data) return 0.0f;
  if (prop.uniform()) return prop[0];
  const usph_pass_context& ctx = pass.context();
  float largest = 0.0f;
  for (uint32_t i = 0; i < ctx.particle_count; ++i)
    if (!ctx.weight || ctx.weight[i * ctx.weight_stride] > 0.0f) largest = std::max(largest, prop[i]);
  return largest;
}

// ---- the reaction to a fluid's boundary term, for solids coupled both ways ----------------------
//
// The fluid (plugins/fluid) treats a neighbor b it is not on as an Akinci et al. 2012 boundary
// particle: with psi = rho0_f V_b (rho0_f = m_f / V_f, the fluid's mass rule) it pushes fluid
// particle f with its own pressure mirrored and holds it back by its own laminar friction,
//   a_f = (-2 psi p_f / (rho_f^2 G) + lambda nu_f psi / rho_f (v_f - v_b).x_fb / (r^2 + eta^2)) grad W(x_fb),
// G the rest lattice's gradient sum and lambda its laminar factor (usph::lattice_constants),
// eta^2 = 0.01 h^2. A solid takes the reaction -m_f a_f (times the fluid's share of f, and of
// the solid's weight on b), so the pair exchanges momentum equal and opposite. Elastic, cloth and
// rigid use this one function; the fluid's `density`, `pressure` and `kinematic_viscosity` are
// the fields it needs of f (declare them with the fluid's type and unit: declare_fluid_fields).
struct FluidReactionConstants {
  float inv_gradient_sum;  // 1 / G
  float laminar_factor;    // lambda
  float eta2;              // 0.01 h^2
};
inline FluidReactionConstants fluid_reaction_constants(const Pass& pass) {
  const LatticeConstants lattice = lattice_constants(pass);
  const float h = pass.support_radius();
  return {1.0f / lattice.sums.gradient, lattice.laminar_factor, 0.01f * h * h};
}

// What the solid needs of a fluid neighbor f.
struct FluidNeighbor {
  Vec3 x, v;
  float mass, volume, density, pressure, viscosity;
};

// The force on boundary particle b (at x_b, moving at v_b, of volume V_b) from fluid neighbor f:
// -m_f a_f, a_f as above, with grad_factor = W.gradient_factor(|x_f - x_b|) (grad W(x) =
// grad_factor x). Zero when f holds no fluid density.
inline Vec3 fluid_boundary_reaction(const FluidReactionConstants& c, Vec3 x_b, Vec3 v_b, float volume_b,
                                    const FluidNeighbor& f, float grad_factor) {
  if (!(f.density > 0.0f) || !(f.volume > 0.0f)) return {};
  const Vec3 x_fb = f.x - x_b;
  const float psi = f.mass / f.volume * volume_b;
  const float inv_rho = 1.0f / f.density;
  const float pressure = -2.0f * psi * f.pressure * inv_rho * inv_rho * c.inv_gradient_sum;
  const float mu = (f.v - v_b).dot(x_fb) / (x_fb.squared_norm() + c.eta2);
  const float friction = c.laminar_factor * f.viscosity * psi * inv_rho * mu;
  return (-f.mass * (pressure + friction) * grad_factor) * x_fb;
}

namespace detail {

inline void copy_message(usph_message* out, const char* text) {
  if (!out || !out->text || out->capacity == 0) return;
  std::size_t n = std::min<std::size_t>(std::strlen(text), out->capacity - 1);
  std::memcpy(out->text, text, n);
  out->text[n] = '\0';
}

template <void (*Fn)(const Pass&)>
uint32_t pass_trampoline(const usph_pass_context* context, const usph_batch* batch,
                         usph_message* error) noexcept {
  try {
    Fn(Pass(*context, batch));
    return USPH_OK;
  } catch (const std::exception& e) {
    copy_message(error, e.what());
  } catch (...) {
    copy_message(error, "unknown exception");
  }
  return USPH_ERROR;
}

}  // namespace detail

// What an emit pass's emit function returns: how many particles to create this step (0: none),
// and in which set (an index of the scene's sets: Pass::find_set).
struct Emission {
  uint32_t count = 0;
  int32_t set = -1;
};

namespace detail {

template <Emission (*Fn)(const Pass&)>
uint32_t emit_trampoline(const usph_pass_context* context, usph_emission* emission, usph_message* error) noexcept {
  try {
    const Emission e = Fn(Pass(*context, nullptr));
    emission->count = e.count;
    emission->set = e.set;
    return USPH_OK;
  } catch (const std::exception& e) {
    copy_message(error, e.what());
  } catch (...) {
    copy_message(error, "unknown exception");
  }
  return USPH_ERROR;
}

// Cluster passes with a reduction or state: the counts come from the declaration (template
// arguments), since a batch carries pointers only.
template <void (*Fn)(const Pass&), uint32_t Reduction, uint32_t State>
uint32_t cluster_trampoline(const usph_pass_context* context, const usph_batch* batch, usph_message* error) noexcept {
  try {
    Pass pass(*context, batch);
    pass.set_cluster_counts(Reduction, State);
    Fn(pass);
    return USPH_OK;
  } catch (const std::exception& e) {
    copy_message(error, e.what());
  } catch (...) {
    copy_message(error, "unknown exception");
  }
  return USPH_ERROR;
}

template <double (*Fn)(const Pass&)>
double time_step_trampoline(const usph_pass_context* context) noexcept {
  try {
    return Fn(Pass(*context, nullptr));
  } catch (...) {
    // NaN: the engine stops the run naming the behavior (the C signature carries no message);
    // "no bound" would let the run explode.
    return std::numeric_limits<double>::quiet_NaN();
  }
}

// 1.3: a place (usph_place_fn): Fn(pass, first, second) -> whether the instance has one. An
// exception gives NaN, which the engine refuses naming the behavior (the C signature carries no
// message), as it does a bound's.
template <bool (*Fn)(const Pass&, Vec3&, Vec3&)>
uint32_t place_trampoline(const usph_pass_context* context, float first[3], float second[3]) noexcept {
  Vec3 a{}, b{};
  try {
    if (!Fn(Pass(*context, nullptr), a, b)) return 0u;
  } catch (...) {
    const float nan = std::numeric_limits<float>::quiet_NaN();
    a = b = Vec3{nan, nan, nan};
  }
  first[0] = a.x, first[1] = a.y, first[2] = a.z;
  second[0] = b.x, second[1] = b.y, second[2] = b.z;
  return 1u;
}

// 1.1: `converged` of an iteration: Fn(pass, sum of the round's reductions, round).
template <bool (*Fn)(const Pass&, const double*, uint32_t)>
uint32_t converged_trampoline(const usph_pass_context* context, const double* reduction, uint32_t round) noexcept {
  try {
    return Fn(Pass(*context, nullptr), reduction, round) ? 1u : 0u;
  } catch (...) {
    return 1u;  // stop the rounds rather than run to the maximum; passes report real errors
  }
}

// Stable storage for the strings a declaration hands across the ABI.
class StringPool {
 public:
  const char* keep(std::string s) { return strings_.emplace_back(std::move(s)).c_str(); }

 private:
  std::deque<std::string> strings_;
};

}  // namespace detail

// ---- declaration builders ----------------------------------------------------------------------

// What a field declaration can add (ABI 1.5): held by index, so declaring more fields keeps it valid.
class FieldBuilder {
 public:
  FieldBuilder(std::vector<usph_field_decl>& fields, std::size_t index) : fields_(fields), index_(index) {}
  // A step's scratch (USPH_FIELD_TRANSIENT in usph/abi.h): not moved by the re-sort, not saved,
  // not in frames; read it only after a pass of the same step wrote it.
  FieldBuilder& transient() {
    fields_[index_].flags |= USPH_FIELD_TRANSIENT;
    return *this;
  }

 private:
  std::vector<usph_field_decl>& fields_;
  std::size_t index_;
};

// Edits one property declaration in place; returned by Behavior::scalar() and friends.
class PropertyBuilder {
 public:
  PropertyBuilder(usph_property_decl& decl, detail::StringPool& pool) : d_(decl), pool_(pool) {}
  PropertyBuilder& range(double lo, double hi) { d_.min_value = lo; d_.max_value = hi; return *this; }
  PropertyBuilder& unit(std::string u) { d_.unit = pool_.keep(std::move(u)); return *this; }
  PropertyBuilder& doc(std::string text) { d_.doc = pool_.keep(std::move(text)); return *this; }
  PropertyBuilder& blend(usph_blend_rule rule) { d_.blend = rule; return *this; }

 private:
  usph_property_decl& d_;
  detail::StringPool& pool_;
};

class PassBuilder {
 public:
  PassBuilder(usph_pass_decl& decl, std::vector<usph_field_access>& accesses,
              detail::StringPool& pool, std::vector<const char*>* after = nullptr)
      : d_(decl), accesses_(accesses), pool_(pool), after_(after) {}
  PassBuilder& reads(std::string field) { return access(USPH_READ, std::move(field)); }
  PassBuilder& reads_neighbors(std::string field) {
    return access(USPH_READ_NEIGHBORS, std::move(field));
  }
  PassBuilder& writes(std::string field) { return access(USPH_WRITE, std::move(field)); }
  PassBuilder& accumulates(std::string field) { return access(USPH_ACCUMULATE, std::move(field)); }
  // 1.1: reads every particle's previous value (Pass::read_previous, and packed candidates)
  // while it writes its own particles' new ones: a velocity filter, a Jacobi step.
  PassBuilder& reads_previous_writes(std::string field) {
    return access(USPH_READ_PREVIOUS_WRITE, std::move(field));
  }
  // 1.1: runs after "behavior_id" (its passes of the same stage) or "behavior_id.pass_name".
  PassBuilder& after(std::string target) {
    after_->push_back(pool_.keep(std::move(target)));
    return *this;
  }
  PassBuilder& radius_factor(float f) { d_.radius_factor = f; return *this; }
  // 1.2: the search radius, in support radii, is the value of this scalar property (the largest
  // over the particles the behavior is on); the pass gets neighbor lists of its own at it.
  PassBuilder& radius_property(const char* property) { d_.radius_property = pool_.keep(property); return *this; }
  // 1.3, with radius_property: the pass's neighbors are only the particles of the set this
  // string property names, and only the particles the behavior is on get lists.
  PassBuilder& neighbor_set_property(const char* property) { d_.neighbor_set_property = pool_.keep(property); return *this; }
  PassBuilder& cluster_field(std::string field) {
    d_.cluster_field = pool_.keep(std::move(field));
    return *this;
  }
  // 1.4, cluster passes: the engine labels `cluster` itself before the pass, with the connected
  // pieces of the particles whose int field `connect` is nonzero (within radius_factor support
  // radii of each other); declares the read of `connect` and the write of `cluster`.
  PassBuilder& clusters_connected_by(std::string connect, std::string cluster) {
    d_.connect_field = pool_.keep(connect);
    cluster_field(cluster);
    reads(std::move(connect));
    return writes(std::move(cluster));
  }
  PassBuilder& antisymmetric() { d_.flags |= USPH_PASS_ANTISYMMETRIC; return *this; }
  // Declares that what the pass accumulates is weight(i) times a weight-free term.
  PassBuilder& weight_linear() { d_.flags |= USPH_PASS_WEIGHT_LINEAR; return *this; }
  // Neighbor passes: takes cell batches with packed candidates (and still accepts neighbor lists).
  PassBuilder& cell_batches() { d_.flags |= USPH_PASS_CELL_BATCHES; return *this; }
  PassBuilder& doc(std::string text) { d_.doc = pool_.keep(std::move(text)); return *this; }
  template <void (*Fn)(const Pass&)>
  PassBuilder& run() { d_.run = &detail::pass_trampoline<Fn>; return *this; }
  // Runs only on particles whose weight turned positive / returned to 0 since the previous step
  // (Pass::transition tells which), before the other passes of its stage.
  PassBuilder& on_weight_rise() { d_.flags |= USPH_PASS_ON_WEIGHT_RISE; return *this; }
  PassBuilder& on_weight_fall() { d_.flags |= USPH_PASS_ON_WEIGHT_FALL; return *this; }
  // USPH_PASS_EMIT passes: how many particles to create, before the step; run<> then sets them.
  template <Emission (*Fn)(const Pass&)>
  PassBuilder& emit() { d_.emit = &detail::emit_trampoline<Fn>; return *this; }

  // Cluster passes (ABI 1.1), declared together: `Reduce` adds Reduction doubles per member
  // chunk into pass.reduction(); `Update` (may be nullptr) runs once per cluster with their sum
  // and pass.cluster_state() (State doubles kept per cluster across steps, in checkpoints)
  // writable; `Run` then scatters chunk by chunk with both read-only. Reduction 0 (and Reduce
  // nullptr): no reduction, `Update` then `Run` once per cluster on all its members.
  template <void (*Reduce)(const Pass&), void (*Update)(const Pass&), void (*Run)(const Pass&), uint32_t Reduction,
            uint32_t State>
  PassBuilder& cluster_reduction() {
    static_assert((Reduction > 0) == (Reduce != nullptr), "a reduction needs both a count and a reduce function");
    d_.reduction_count = Reduction;
    d_.cluster_state_count = State;
    if constexpr (Reduce != nullptr) d_.reduce = &detail::cluster_trampoline<Reduce, Reduction, State>;
    if constexpr (Update != nullptr) d_.update = &detail::cluster_trampoline<Update, Reduction, State>;
    d_.run = &detail::cluster_trampoline<Run, Reduction, State>;
    return *this;
  }

 private:
  PassBuilder& access(uint32_t mode, std::string field) {
    usph_field_access a{};
    a.struct_size = sizeof(usph_field_access);
    a.access = mode;
    a.field = pool_.keep(std::move(field));
    accesses_.push_back(a);
    return *this;
  }
  usph_pass_decl& d_;
  std::vector<usph_field_access>& accesses_;
  detail::StringPool& pool_;
  std::vector<const char*>* after_;
};

// 1.1: edits one iteration declaration in place; returned by Behavior::iteration().
class IterationBuilder {
 public:
  IterationBuilder(usph_iteration_decl& decl, detail::StringPool& pool) : d_(decl), pool_(pool) {}
  IterationBuilder& rounds(uint32_t at_least, uint32_t at_most) {
    d_.min_rounds = at_least;
    d_.max_rounds = at_most;
    return *this;
  }
  // An int property of the behavior giving the maximum (its largest value where it is on).
  IterationBuilder& max_rounds_property(std::string name) {
    d_.max_rounds_property = pool_.keep(std::move(name));
    return *this;
  }
  IterationBuilder& doc(std::string text) { d_.doc = pool_.keep(std::move(text)); return *this; }

 private:
  usph_iteration_decl& d_;
  detail::StringPool& pool_;
};

// A behavior declaration. Build it once (a function-local static through USPH_PLUGIN) and it
// stays valid, with every string and array it hands out, for the life of the library.
class Behavior {
 public:
  Behavior(std::string id, std::string version, std::string doc) {
    id_ = pool_.keep(std::move(id));
    version_ = pool_.keep(std::move(version));
    doc_ = pool_.keep(std::move(doc));
  }
  Behavior(Behavior&&) = default;
  Behavior(const Behavior&) = delete;

  PropertyBuilder scalar(std::string name, double value) {
    return property(USPH_PROP_SCALAR, std::move(name), {value, 0, 0});
  }
  PropertyBuilder integer(std::string name, int value) {
    return property(USPH_PROP_INT, std::move(name), {double(value), 0, 0}).blend(USPH_BLEND_DOMINANT);
  }
  PropertyBuilder boolean(std::string name, bool value) {
    return property(USPH_PROP_BOOL, std::move(name), {value ? 1.0 : 0.0, 0, 0})
        .range(0, 1).blend(USPH_BLEND_DOMINANT);
  }
  PropertyBuilder vec3(std::string name, std::initializer_list<double> value) {
    double v[3] = {0, 0, 0};
    std::copy_n(value.begin(), std::min<std::size_t>(3, value.size()), v);
    return property(USPH_PROP_VEC3, std::move(name), {v[0], v[1], v[2]});
  }
  PropertyBuilder string(std::string name, std::string value) {
    auto b = property(USPH_PROP_STRING, std::move(name), {0, 0, 0});
    properties_.back().default_string = pool_.keep(std::move(value));
    return b.blend(USPH_BLEND_DOMINANT);
  }
  PropertyBuilder enumeration(std::string name, std::vector<std::string> choices, int value) {
    auto b = property(USPH_PROP_ENUM, std::move(name), {double(value), 0, 0});
    auto& list = choice_lists_.emplace_back();
    for (auto& c : choices) list.push_back(pool_.keep(std::move(c)));
    properties_.back().choices = list.data();
    properties_.back().choice_count = static_cast<uint32_t>(list.size());
    return b.range(0, double(list.size()) - 1).blend(USPH_BLEND_DOMINANT);
  }

  // A field this behavior adds to every particle.
  FieldBuilder field(std::string name, usph_field_type type, double initial_value, std::string unit,
                     std::string doc) {
    usph_field_decl f{};
    f.struct_size = sizeof(usph_field_decl);
    f.type = type;
    f.name = pool_.keep(std::move(name));
    f.initial_value = initial_value;
    f.unit = pool_.keep(std::move(unit));
    f.doc = pool_.keep(std::move(doc));
    fields_.push_back(f);
    return FieldBuilder(fields_, fields_.size() - 1);
  }

  // ABI 1.1, per-particle state: `components` floats or int32 per particle (every one starts at
  // initial_value), or a list of up to `capacity` entries of `components` 32-bit words (starts
  // empty). See usph_field_type in usph/abi.h for the layout.
  FieldBuilder floats_field(std::string name, uint32_t components, double initial_value, std::string unit, std::string doc) {
    field(std::move(name), USPH_FIELD_FLOATS, initial_value, std::move(unit), std::move(doc));
    fields_.back().components = components;
    return FieldBuilder(fields_, fields_.size() - 1);
  }
  FieldBuilder ints_field(std::string name, uint32_t components, double initial_value, std::string unit, std::string doc) {
    field(std::move(name), USPH_FIELD_INTS, initial_value, std::move(unit), std::move(doc));
    fields_.back().components = components;
    return FieldBuilder(fields_, fields_.size() - 1);
  }
  FieldBuilder list_field(std::string name, uint32_t components, uint32_t capacity, std::string unit, std::string doc) {
    field(std::move(name), USPH_FIELD_LIST, 0.0, std::move(unit), std::move(doc));
    fields_.back().components = components;
    fields_.back().capacity = capacity;
    return FieldBuilder(fields_, fields_.size() - 1);
  }

  PassBuilder pass(std::string name, usph_pass_kind kind, usph_stage stage) {
    usph_pass_decl& p = passes_.emplace_back();
    p = usph_pass_decl{};
    p.struct_size = sizeof(usph_pass_decl);
    p.kind = kind;
    p.stage = stage;
    p.name = pool_.keep(std::move(name));
    p.doc = pool_.keep("");
    p.radius_factor = 1.0f;
    return PassBuilder(p, pass_accesses_.emplace_back(), pool_, &pass_afters_.emplace_back());
  }

  // 1.1: passes of this behavior (declared before, all of one stage) repeated in rounds until
  // Converged(pass, sum of the round's reductions, round) returns true, with reduction_count
  // doubles per batch (Pass::reduction()).
  template <bool (*Converged)(const Pass&, const double*, uint32_t)>
  IterationBuilder iteration(std::string name, std::initializer_list<const char*> passes, uint32_t reduction_count) {
    auto& names = iteration_passes_.emplace_back();
    for (const char* pass : passes) names.push_back(pool_.keep(pass));
    usph_iteration_decl& it = iterations_.emplace_back();
    it = usph_iteration_decl{};
    it.struct_size = sizeof(usph_iteration_decl);
    it.name = pool_.keep(std::move(name));
    it.doc = pool_.keep("");
    it.reduction_count = reduction_count;
    it.converged = &detail::converged_trampoline<Converged>;
    return IterationBuilder(it, pool_);
  }

  template <double (*Fn)(const Pass&)>
  void time_step_bound() { time_step_bound_ = &detail::time_step_trampoline<Fn>; }

  // 1.3: standard fields (USPH_FIELD_MASS, ...) the time-step bound reads with pass.read(...),
  // as the previous step left them (usph_behavior_decl.time_step_fields).
  void time_step_reads(std::initializer_list<const char*> fields) {
    for (const char* f : fields) time_step_fields_.push_back(pool_.keep(f));
  }

  // 1.3: the box the behavior keeps particles inside, from its properties at t = 0:
  // Fn(pass, lower, upper) (usph_behavior_decl.confines; walls such as box_walls).
  template <bool (*Fn)(const Pass&, Vec3&, Vec3&)>
  void confines() { confines_ = &detail::place_trampoline<Fn>; }
  // 1.3: where the behavior creates particles, from its properties at t = 0: Fn(pass, point,
  // direction) (usph_behavior_decl.source; an emitter's nozzle). The engine refuses an emitter
  // outside every wall that aims at none.
  template <bool (*Fn)(const Pass&, Vec3&, Vec3&)>
  void source() { source_ = &detail::place_trampoline<Fn>; }

  // 1.2: the fewest particles the behavior can act on in one set; a scene giving it fewer is
  // refused before the run, naming the place (usph_behavior_decl.min_set_particles).
  void min_set_particles(uint32_t count) { min_set_particles_ = count; }

  // The C declaration. Valid while this object lives; do not add to it afterwards.
  const usph_behavior_decl& decl() {
    for (std::size_t k = 0; k < passes_.size(); ++k) {
      passes_[k].accesses = pass_accesses_[k].data();
      passes_[k].access_count = static_cast<uint32_t>(pass_accesses_[k].size());
      passes_[k].after = pass_afters_[k].data();
      passes_[k].after_count = static_cast<uint32_t>(pass_afters_[k].size());
    }
    for (std::size_t k = 0; k < iterations_.size(); ++k) {
      iterations_[k].passes = iteration_passes_[k].data();
      iterations_[k].pass_count = static_cast<uint32_t>(iteration_passes_[k].size());
    }
    packed_iterations_.assign(iterations_.begin(), iterations_.end());
    packed_properties_.assign(properties_.begin(), properties_.end());
    packed_passes_.assign(passes_.begin(), passes_.end());
    decl_ = usph_behavior_decl{};
    decl_.struct_size = sizeof(usph_behavior_decl);
    decl_.id = id_;
    decl_.version = version_;
    decl_.doc = doc_;
    decl_.properties = packed_properties_.data();
    decl_.property_count = static_cast<uint32_t>(packed_properties_.size());
    decl_.fields = fields_.data();
    decl_.field_count = static_cast<uint32_t>(fields_.size());
    decl_.passes = packed_passes_.data();
    decl_.pass_count = static_cast<uint32_t>(packed_passes_.size());
    decl_.time_step_bound = time_step_bound_;
    decl_.iterations = packed_iterations_.data();
    decl_.iteration_count = static_cast<uint32_t>(packed_iterations_.size());
    decl_.min_set_particles = min_set_particles_;
    decl_.time_step_fields = time_step_fields_.data();
    decl_.time_step_field_count = static_cast<uint32_t>(time_step_fields_.size());
    decl_.confines = confines_;
    decl_.source = source_;
    return decl_;
  }

 private:
  PropertyBuilder property(usph_property_type type, std::string name, std::array<double, 3> value) {
    usph_property_decl& p = properties_.emplace_back();
    p = usph_property_decl{};
    p.struct_size = sizeof(usph_property_decl);
    p.type = type;
    p.blend = USPH_BLEND_MEAN;
    p.name = pool_.keep(std::move(name));
    std::copy(value.begin(), value.end(), p.default_value);
    p.min_value = -1e30;
    p.max_value = 1e30;
    p.default_string = pool_.keep("");
    p.unit = pool_.keep("1");
    p.doc = pool_.keep("");
    return PropertyBuilder(p, pool_);
  }

  detail::StringPool pool_;
  const char* id_;
  const char* version_;
  const char* doc_;
  // Deques keep builders' references valid while declaring; decl() packs them contiguously.
  std::deque<usph_property_decl> properties_;
  std::deque<std::vector<const char*>> choice_lists_;
  std::vector<usph_field_decl> fields_;
  std::deque<usph_pass_decl> passes_;
  std::vector<usph_property_decl> packed_properties_;
  std::vector<usph_pass_decl> packed_passes_;
  std::deque<std::vector<usph_field_access>> pass_accesses_;
  std::deque<std::vector<const char*>> pass_afters_;          // 1.1
  std::deque<usph_iteration_decl> iterations_;                // 1.1
  std::deque<std::vector<const char*>> iteration_passes_;
  std::vector<usph_iteration_decl> packed_iterations_;
  usph_time_step_fn time_step_bound_ = nullptr;
  uint32_t min_set_particles_ = 0;  // 1.2
  std::vector<const char*> time_step_fields_;  // 1.3
  usph_place_fn confines_ = nullptr;            // 1.3
  usph_place_fn source_ = nullptr;              // 1.3
  usph_behavior_decl decl_{};
};

// Declares the shared wall fields of usph/standard_names.h (wall_volume, wall_gradient) with
// their type, unit and doc: for walls that write them and for what reads them.
inline void declare_wall_fields(Behavior& b) {
  b.field(USPH_FIELD_WALL_VOLUME, USPH_FIELD_FLOAT, 0.0, "1",
          "Share of the kernel support inside solid walls (integral of W over them), times the walls' weight.");
  b.field(USPH_FIELD_WALL_GRADIENT, USPH_FIELD_VEC3, 0.0, "1/m", "Gradient of wall_volume.");
  b.field(USPH_FIELD_WALL_MOMENT, USPH_FIELD_VEC3, 0.0, "1",
          "Walls' moment sum V_b grad W (x_b - x)^T, diagonal (xx, yy, zz), times the walls' weight.");
  b.field(USPH_FIELD_WALL_MOMENT_CROSS, USPH_FIELD_VEC3, 0.0, "1", "Walls' moment, off-diagonal (xy, xz, yz).");
}

// Declares the body_acceleration field of usph/standard_names.h: body forces (gravity) accumulate
// into it, fluids read it to extrapolate their pressure into walls.
inline void declare_body_acceleration_field(Behavior& b) {
  b.field(USPH_FIELD_BODY_ACCELERATION, USPH_FIELD_VEC3, 0.0, "m/s^2",
          "Body acceleration (gravity) of the particle, times the body force's weight.");
}

// Declares the temperature field of usph/standard_names.h (float, K, 293.15 K at the start) with
// its doc: for behaviors that heat, conduct or read it, so that they all share one column.
inline void declare_temperature_field(Behavior& b) {
  b.field(USPH_FIELD_TEMPERATURE, USPH_FIELD_FLOAT, 293.15, "K", "Temperature.");
}

// Declares the fluid's fields that solids read at fluid neighbors for fluid_boundary_reaction,
// with the fluid's type, unit and doc (plugins/fluid writes them; without a fluid they stay 0
// and a solid feels nothing).
inline void declare_fluid_fields(Behavior& b) {
  b.field("density", USPH_FIELD_FLOAT, 0.0, "kg/m^3", "SPH density by summation.");
  b.field("pressure", USPH_FIELD_FLOAT, 0.0, "Pa", "Tait pressure, clamped at 0.");
  b.field("kinematic_viscosity", USPH_FIELD_FLOAT, 0.0, "m^2/s",
          "The fluid's kinematic viscosity at the particle (its blended `viscosity`): what solids need for the "
          "reaction to its laminar friction.");
}

// The plugin: a library with one or more behaviors.
class Plugin {
 public:
  Plugin(std::string name, std::string version, std::string doc) {
    name_ = pool_.keep(std::move(name));
    version_ = pool_.keep(std::move(version));
    doc_ = pool_.keep(std::move(doc));
  }
  Plugin& add(Behavior behavior) {
    behaviors_.push_back(std::move(behavior));
    return *this;
  }
  const usph_plugin* c_plugin() {
    decls_.clear();
    for (auto& b : behaviors_) decls_.push_back(b.decl());
    plugin_ = usph_plugin{};
    plugin_.struct_size = sizeof(usph_plugin);
    plugin_.abi_major = USPH_ABI_MAJOR;
    plugin_.abi_minor = USPH_ABI_MINOR;
    plugin_.name = name_;
    plugin_.version = version_;
    plugin_.doc = doc_;
    plugin_.behaviors = decls_.data();
    plugin_.behavior_count = static_cast<uint32_t>(decls_.size());
    return &plugin_;
  }

 private:
  detail::StringPool pool_;
  const char* name_;
  const char* version_;
  const char* doc_;
  std::deque<Behavior> behaviors_;
  std::vector<usph_behavior_decl> decls_;
  usph_plugin plugin_{};
};

}  // namespace usph

// Defines the exported entry point. The arguments after the doc string are behavior
// factories: functions taking nothing and returning a usph::Behavior. Built once, on first call, thread-safely.
#define USPH_PLUGIN(name, version, doc, ...)                                                    \
  extern "C" USPH_EXPORT const usph_plugin* usph_plugin_entry(uint32_t host_abi_major,         \
                                                              uint32_t /*host_abi_minor*/) {   \
    if (host_abi_major != USPH_ABI_MAJOR) return nullptr;                                       \
    static const usph_plugin* plugin = [] {                                                     \
      static usph::Plugin p(name, version, doc);                                                \
      for (auto* make : {__VA_ARGS__}) p.add(make());                                           \
      return p.c_plugin();                                                                      \
    }();                                                                                        \
    return plugin;                                                                              \
  }
