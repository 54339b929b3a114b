#include <doctest/doctest.h>

#include <stdexcept>
#include <string>
#include <vector>

#include "particles.hpp"

using usph::engine::FieldInfo;
using usph::engine::ParticleStore;

namespace {

FieldInfo field(const char* name, usph_field_type type, double initial = 0.0, const char* owner = "engine") {
  FieldInfo info;
  info.name = name;
  info.type = type;
  info.initial_value = initial;
  info.owner = owner;
  return info;
}

}  // namespace

TEST_CASE("add_field returns the existing field and refuses a type clash") {
  ParticleStore store;
  const int density = store.add_field(field("density", USPH_FIELD_FLOAT));
  const int velocity = store.add_field(field("velocity", USPH_FIELD_VEC3));
  CHECK(density != velocity);
  CHECK(store.field_count() == 2);
  CHECK(store.add_field(field("density", USPH_FIELD_FLOAT, 5.0, "fluid")) == density);
  CHECK(store.field_count() == 2);
  CHECK(store.info(density).initial_value == 0.0);  // the first declaration stays
  CHECK(store.find("velocity") == velocity);
  CHECK(store.find("pressure") == -1);
  try {
    store.add_field(field("density", USPH_FIELD_INT, 0.0, "elastic"));
    FAIL("a type clash must throw");
  } catch (const std::invalid_argument& error) {
    const std::string message = error.what();
    CHECK(message.find("density") != std::string::npos);
    CHECK(message.find("engine") != std::string::npos);
    CHECK(message.find("elastic") != std::string::npos);
  }
  CHECK(store.field_count() == 2);
}

TEST_CASE("new particles and new fields get the initial value") {
  ParticleStore store;
  const int mass = store.add_field(field("mass", USPH_FIELD_FLOAT, 0.25));
  const int phase = store.add_field(field("phase", USPH_FIELD_INT, 3.0));
  const int normal = store.add_field(field("normal", USPH_FIELD_VEC3, -1.5));
  store.resize(4);
  CHECK(store.size() == 4);
  for (uint32_t i = 0; i < 4; ++i) {
    CHECK(store.floats(mass)[i] == 0.25f);
    CHECK(store.ints(phase)[i] == 3);
    for (int c = 0; c < 3; ++c) CHECK(store.floats(normal, c)[i] == -1.5f);
  }
  // A field added later reaches the existing particles too.
  const int temperature = store.add_field(field("temperature", USPH_FIELD_FLOAT, 293.0));
  for (uint32_t i = 0; i < 4; ++i) CHECK(store.floats(temperature)[i] == 293.0f);
}

TEST_CASE("resize keeps the particles that stay and initializes the new ones") {
  ParticleStore store;
  const int value = store.add_field(field("value", USPH_FIELD_FLOAT, 7.0));
  const int tag = store.add_field(field("tag", USPH_FIELD_INT, -2.0));
  store.resize(5);
  for (uint32_t i = 0; i < 5; ++i) {
    store.floats(value)[i] = float(i);
    store.ints(tag)[i] = int(10 * i);
  }
  store.resize(3);
  CHECK(store.size() == 3);
  store.resize(6);
  for (uint32_t i = 0; i < 3; ++i) {
    CHECK(store.floats(value)[i] == float(i));
    CHECK(store.ints(tag)[i] == int(10 * i));
  }
  for (uint32_t i = 3; i < 6; ++i) {  // particles 3 and 4 were dropped: they come back fresh
    CHECK(store.floats(value)[i] == 7.0f);
    CHECK(store.ints(tag)[i] == -2);
  }
  store.reserve(100);
  CHECK(store.size() == 6);
  store.resize(0);
  CHECK(store.size() == 0);
}

TEST_CASE("permute moves every field consistently") {
  ParticleStore store;
  const int scalar = store.add_field(field("scalar", USPH_FIELD_FLOAT));
  const int id = store.add_field(field("id", USPH_FIELD_INT));
  const int vector = store.add_field(field("vector", USPH_FIELD_VEC3));
  const uint32_t n = 7;
  store.resize(n);
  for (uint32_t i = 0; i < n; ++i) {
    store.floats(scalar)[i] = 0.5f * i;
    store.ints(id)[i] = int(i);
    for (int c = 0; c < 3; ++c) store.floats(vector, c)[i] = float(100 * c + i);
  }
  const std::vector<uint32_t> order = {3, 0, 6, 1, 5, 2, 4};
  for (int round = 0; round < 2; ++round) {  // the second round reuses the scratch buffers
    std::vector<int> before(store.ints(id), store.ints(id) + n);
    store.permute(order);
    for (uint32_t i = 0; i < n; ++i) {
      const int old = before[order[i]];  // particle i is the old particle order[i]
      CHECK(store.ints(id)[i] == old);
      CHECK(store.floats(scalar)[i] == 0.5f * old);
      for (int c = 0; c < 3; ++c) CHECK(store.floats(vector, c)[i] == float(100 * c + old));
    }
  }
}

TEST_CASE("bytes counts the particle data") {
  ParticleStore store;
  CHECK(store.bytes() == 0);
  store.add_field(field("a", USPH_FIELD_FLOAT));
  store.add_field(field("b", USPH_FIELD_VEC3));
  store.add_field(field("c", USPH_FIELD_INT));
  store.resize(1000);
  const std::size_t per_particle = 4 + 3 * 4 + 4;
  CHECK(store.bytes() >= 1000 * per_particle);
  CHECK(store.bytes() < 2 * 1000 * per_particle);
  const std::size_t before = store.bytes();
  store.resize(500);  // shrinking keeps the capacity
  CHECK(store.bytes() == before);
  store.reserve(4000);
  CHECK(store.bytes() >= 4000 * per_particle);
}

TEST_CASE("fields never written stay at their initial value through permutes, and reset_to_initial restores that") {
  ParticleStore store;
  const int written = store.add_field(field("written", USPH_FIELD_FLOAT));
  const int untouched = store.add_field(field("untouched", USPH_FIELD_VEC3, 2.5));
  const int phase = store.add_field(field("phase", USPH_FIELD_INT, 7.0));
  store.resize(1000);
  const ParticleStore& read = store;
  CHECK(read.at_initial(written));
  (void)read.floats(written);  // reading does not count as a write
  CHECK(read.at_initial(written));
  float* w = store.floats(written);
  for (uint32_t i = 0; i < 1000; ++i) w[i] = static_cast<float>(i);
  CHECK_FALSE(read.at_initial(written));
  std::vector<uint32_t> order(1000);
  for (uint32_t i = 0; i < 1000; ++i) order[i] = 999 - i;
  store.permute(order);
  for (uint32_t i = 0; i < 1000; ++i) {
    REQUIRE(read.floats(written)[i] == static_cast<float>(999 - i));
    REQUIRE(read.floats(untouched, 2)[i] == 2.5f);
    REQUIRE(read.ints(phase)[i] == 7);
  }
  CHECK(read.at_initial(untouched));
  CHECK(read.at_initial(phase));
  store.resize(1200);  // new particles get the initial value: still true
  CHECK(read.at_initial(untouched));
  store.reset_to_initial(written);
  CHECK(read.at_initial(written));
  for (uint32_t i = 0; i < 1200; ++i) REQUIRE(read.floats(written)[i] == 0.0f);
  store.ints(phase)[3] = 1;
  store.reset_to_initial(phase);
  CHECK(read.ints(phase)[3] == 7);
}

namespace {

FieldInfo state_field(const char* name, usph_field_type type, uint32_t components, uint32_t capacity = 1,
                      double initial = 0.0) {
  FieldInfo info = field(name, type, initial, "elastic");
  info.components = components;
  info.capacity = capacity;
  return info;
}

// Particle i's list gets i % 4 entries of (10 * i + k, k) words.
void fill_list(ParticleStore& store, int list, uint32_t n, uint32_t capacity) {
  for (uint32_t i = 0; i < n; ++i) {
    store.list_counts(list)[i] = int32_t(i % 4);
    for (uint32_t k = 0; k < i % 4; ++k) {
      store.list_words(list)[(i * capacity + k) * 2 + 0] = 10 * i + k;
      store.list_words(list)[(i * capacity + k) * 2 + 1] = k;
    }
  }
}

void check_list(const ParticleStore& store, int list, uint32_t i, uint32_t old, uint32_t capacity) {
  REQUIRE(store.list_counts(list)[i] == int32_t(old % 4));
  for (uint32_t k = 0; k < old % 4; ++k) {
    REQUIRE(store.list_words(list)[(i * capacity + k) * 2 + 0] == 10 * old + k);
    REQUIRE(store.list_words(list)[(i * capacity + k) * 2 + 1] == k);
  }
}

}  // namespace

TEST_CASE("floats, ints and list fields: new particles get the initial value, lists start empty") {
  ParticleStore store;
  const int gradient = store.add_field(state_field("gradient", USPH_FIELD_FLOATS, 9, 1, 1.5));
  const int flags = store.add_field(state_field("flags", USPH_FIELD_INTS, 2, 1, 4.0));
  const int list = store.add_field(state_field("reference", USPH_FIELD_LIST, 4, 8));
  CHECK(store.words_per_particle(gradient) == 9);
  CHECK(store.words_per_particle(flags) == 2);
  CHECK(store.words_per_particle(list) == 32);
  store.resize(5);
  for (uint32_t w = 0; w < 5 * 9; ++w) CHECK(store.floats(gradient)[w] == 1.5f);
  for (uint32_t w = 0; w < 5 * 2; ++w) CHECK(store.ints(flags)[w] == 4);
  for (uint32_t i = 0; i < 5; ++i) CHECK(store.list_counts(list)[i] == 0);
  // A clash of sizes is refused like a clash of types.
  CHECK_THROWS_AS(store.add_field(state_field("gradient", USPH_FIELD_FLOATS, 4)), std::invalid_argument);
  CHECK(store.add_field(state_field("gradient", USPH_FIELD_FLOATS, 9)) == gradient);
}

TEST_CASE("permute moves whole rows of floats, ints and lists") {
  ParticleStore store;
  const int id = store.add_field(field("id", USPH_FIELD_INT));
  const int gradient = store.add_field(state_field("gradient", USPH_FIELD_FLOATS, 9));
  const int flags = store.add_field(state_field("flags", USPH_FIELD_INTS, 3));
  const uint32_t capacity = 5;
  const int list = store.add_field(state_field("reference", USPH_FIELD_LIST, 2, capacity));
  const uint32_t n = 7;
  store.resize(n);
  for (uint32_t i = 0; i < n; ++i) {
    store.ints(id)[i] = int(i);
    for (uint32_t c = 0; c < 9; ++c) store.floats(gradient)[i * 9 + c] = float(100 * i + c);
    for (uint32_t c = 0; c < 3; ++c) store.ints(flags)[i * 3 + c] = int(-10 * i - c);
  }
  fill_list(store, list, n, capacity);
  const std::vector<uint32_t> order = {3, 0, 6, 1, 5, 2, 4};
  for (int round = 0; round < 3; ++round) {  // later rounds reuse the scratch buffers
    const std::vector<int> before(store.ints(id), store.ints(id) + n);
    store.permute(order);
    for (uint32_t i = 0; i < n; ++i) {
      const int old = before[order[i]];
      REQUIRE(store.ints(id)[i] == old);
      for (uint32_t c = 0; c < 9; ++c) REQUIRE(store.floats(gradient)[i * 9 + c] == float(100 * old + c));
      for (uint32_t c = 0; c < 3; ++c) REQUIRE(store.ints(flags)[i * 3 + c] == int(-10 * old - int(c)));
      check_list(store, list, i, uint32_t(old), capacity);
    }
  }
}

TEST_CASE("permute with a shorter order removes the particles it leaves out, their list entries with them") {
  ParticleStore store;
  const int id = store.add_field(field("id", USPH_FIELD_INT));
  const int untouched = store.add_field(field("untouched", USPH_FIELD_FLOAT, 2.0));
  const int gradient = store.add_field(state_field("gradient", USPH_FIELD_FLOATS, 4));
  const uint32_t capacity = 3;
  const int list = store.add_field(state_field("reference", USPH_FIELD_LIST, 2, capacity));
  const uint32_t n = 9;
  store.resize(n);
  for (uint32_t i = 0; i < n; ++i) {
    store.ints(id)[i] = int(i);
    for (uint32_t c = 0; c < 4; ++c) store.floats(gradient)[i * 4 + c] = float(i);
  }
  fill_list(store, list, n, capacity);
  const std::vector<uint32_t> kept = {8, 2, 5, 3};  // 0, 1, 4, 6 and 7 go
  store.permute(kept);
  REQUIRE(store.size() == 4);
  for (uint32_t i = 0; i < 4; ++i) {
    CHECK(store.ints(id)[i] == int(kept[i]));
    CHECK(store.floats(untouched)[i] == 2.0f);
    for (uint32_t c = 0; c < 4; ++c) CHECK(store.floats(gradient)[i * 4 + c] == float(kept[i]));
    check_list(store, list, i, kept[i], capacity);
  }
  // Particles appended after the removal start fresh: no entries of the removed ones come back.
  store.resize(9);
  for (uint32_t i = 4; i < 9; ++i) {
    CHECK(store.ints(id)[i] == 0);
    CHECK(store.list_counts(list)[i] == 0);
    CHECK(store.floats(gradient)[i * 4] == 0.0f);
  }
  CHECK_THROWS_AS(store.permute(std::vector<uint32_t>(10, 0)), std::invalid_argument);
}

TEST_CASE("appending particles a few at a time grows the storage geometrically") {
  ParticleStore store;
  const int value = store.add_field(field("value", USPH_FIELD_FLOAT));
  const int list = store.add_field(state_field("reference", USPH_FIELD_LIST, 4, 16));
  store.resize(1000);
  int reallocations = 0;
  const float* data = store.floats(value);
  const uint32_t* words = store.list_words(list);
  for (uint32_t n = 1001; n <= 3000; ++n) {
    store.resize(n);
    if (store.floats(value) != data || store.list_words(list) != words) ++reallocations;
    data = store.floats(value);
    words = store.list_words(list);
  }
  CHECK(store.reserved() >= 3000);
  CHECK(reallocations <= 3);  // 1000 -> 1500 -> 2250 -> 3375
}

TEST_CASE("bytes counts state fields, and reset_to_initial and zero handle them") {
  ParticleStore store;
  const int gradient = store.add_field(state_field("gradient", USPH_FIELD_FLOATS, 9, 1, 1.0));
  const int list = store.add_field(state_field("reference", USPH_FIELD_LIST, 4, 16));
  store.resize(100);
  CHECK(store.bytes() >= 100 * (9 + 4 * 16 + 1) * 4);
  store.list_counts(list)[7] = 3;
  store.floats(gradient)[7 * 9 + 8] = 5.0f;
  store.reset_to_initial(list);
  CHECK(store.list_counts(list)[7] == 0);
  store.zero({gradient});
  for (uint32_t w = 0; w < 100 * 9; ++w) REQUIRE(store.floats(gradient)[w] == 0.0f);
  store.reset_to_initial(gradient);
  for (uint32_t w = 0; w < 100 * 9; ++w) REQUIRE(store.floats(gradient)[w] == 1.0f);
}
