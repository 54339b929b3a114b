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
