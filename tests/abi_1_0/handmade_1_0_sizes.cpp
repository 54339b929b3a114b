// What a plugin built against ABI 1.0 hands this loader, made by hand with today's structs: every
// field, pass and behavior declaration says its 1.0 struct_size (the offset of its first 1.1
// member), the arrays are laid out at that stride, and the bytes after the last struct of each
// array, where 1.1 members would be, are poison (0xA5) the loader must never read. It declares
// ABI 1.0 and loads; its passes run: `mark` sets `marked` to 1 and `double_mark`, the second pass,
// sets `marked_twice` to 2 * marked, each where the behavior has weight.
#include "handmade.hpp"

#include <cstring>

namespace {

constexpr uint32_t kFieldSize = offsetof(usph_field_decl, components);
constexpr uint32_t kPassSize = offsetof(usph_pass_decl, after);
constexpr uint32_t kBehaviorSize = offsetof(usph_behavior_decl, iterations);

// N structs of `size` bytes each, back to back (so the loader must walk them at the declared
// stride), then poison the size of a whole struct.
template <class T, std::size_t N>
class Packed {
 public:
  Packed(const T (&items)[N], uint32_t size) {
    std::memset(bytes_, 0xA5, sizeof bytes_);
    for (std::size_t k = 0; k < N; ++k) {
      T item = items[k];
      item.struct_size = size;
      std::memcpy(bytes_ + k * size, &item, size);
    }
  }
  const T* get() const { return reinterpret_cast<const T*>(bytes_); }

 private:
  alignas(T) unsigned char bytes_[N * sizeof(T) + sizeof(T)];
};

float weight(const usph_pass_context* context, uint32_t i) { return context->weight[i * context->weight_stride]; }
float* floats(const usph_pass_context* context, uint32_t k) { return static_cast<float*>(context->fields[k].data[0]); }

uint32_t mark(const usph_pass_context* context, const usph_batch* batch, usph_message*) {
  float* marked = floats(context, 0);
  for (uint32_t i = batch->begin; i < batch->end; ++i)
    if (weight(context, i) > 0.0f) marked[i] = 1.0f;
  return USPH_OK;
}

uint32_t double_mark(const usph_pass_context* context, const usph_batch* batch, usph_message*) {
  const float* marked = floats(context, 0);
  float* twice = floats(context, 1);
  for (uint32_t i = batch->begin; i < batch->end; ++i)
    if (weight(context, i) > 0.0f) twice[i] = 2.0f * marked[i];
  return USPH_OK;
}

constexpr usph_field_decl kFields[] = {
    {.struct_size = 0, .type = USPH_FIELD_FLOAT, .name = "marked", .initial_value = 0.0, .unit = "1",
     .doc = "1 once `mark` ran on the particle.", .components = 0, .capacity = 0},
    {.struct_size = 0, .type = USPH_FIELD_FLOAT, .name = "marked_twice", .initial_value = 0.0, .unit = "1",
     .doc = "2 * marked, set by `double_mark`.", .components = 0, .capacity = 0}};
constexpr usph_field_access kMarkAccesses[] = {handmade::access(USPH_WRITE, "marked")};
constexpr usph_field_access kDoubleAccesses[] = {handmade::access(USPH_READ, "marked"),
                                                 handmade::access(USPH_WRITE, "marked_twice")};

usph_pass_decl pass(const char* name, uint32_t stage, const usph_field_access* accesses, uint32_t count, usph_pass_fn run) {
  usph_pass_decl p = handmade::pass(accesses, count);
  p.name = name;
  p.doc = "Marks the particles the behavior is on.";
  p.stage = stage;
  p.run = run;
  return p;
}

const usph_plugin* make_plugin() {
  static const usph_pass_decl passes[] = {
      pass("mark", USPH_STAGE_STATE, kMarkAccesses, 1, &mark),
      pass("double_mark", USPH_STAGE_FORCE, kDoubleAccesses, 2, &double_mark)};
  static const Packed<usph_field_decl, 2> fields(kFields, kFieldSize);
  static const Packed<usph_pass_decl, 2> packed_passes(passes, kPassSize);
  usph_behavior_decl behavior = handmade::behavior("sized_1_0", packed_passes.get(), fields.get(), 2);
  behavior.pass_count = 2;
  behavior.doc = "ABI 1.0 declarations made by hand.";
  static const Packed<usph_behavior_decl, 1> behaviors({behavior}, kBehaviorSize);
  static const usph_plugin plugin = handmade::plugin("sized_1_0", behaviors.get(), 1, 0);
  return &plugin;
}

}  // namespace

extern "C" USPH_EXPORT const usph_plugin* usph_plugin_entry(uint32_t host_abi_major, uint32_t) {
  return host_abi_major == 1 ? make_plugin() : nullptr;
}
