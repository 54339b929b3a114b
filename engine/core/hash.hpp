// 64-bit FNV-1a: scene identity and checkpoint checksums (not for security).
#pragma once

#include <cstddef>
#include <cstdint>

namespace usph::engine {

inline uint64_t fnv1a(const void* data, std::size_t size, uint64_t seed = 0xcbf29ce484222325ull) {
  uint64_t h = seed;
  const auto* bytes = static_cast<const unsigned char*>(data);
  for (std::size_t k = 0; k < size; ++k) h = (h ^ bytes[k]) * 0x100000001b3ull;
  return h;
}

}  // namespace usph::engine
