// Compiles a loop file once per SIMD backend of usph/simd.hpp — no include guard, by design:
//
//   #define USPH_SIMD_PATHS_FILE "my_loops.inc"   // the loops, written against a backend S
//   #include <usph/simd_paths.inc>
//
// defines, in the enclosing namespace, `scalar_path` (S = usph::simd::Scalar) and on x86-64
// `avx2_path` and `avx512_path` (S = Avx2, Avx512), each compiled for its instruction set only,
// each holding what the loop file defines. USPH_SIMD_PICK(name) then gives the processor's best
// `<path>::name` (capped by the environment variable USPH_SIMD; USPH_SIMD_PICK_AT(level, name)
// the one of a given usph::simd::Level); call it once and keep the pointer. Include it again with another USPH_SIMD_PATHS_FILE for other loops. The loop file is
// found on the include path (usph_add_behavior_plugin() puts the plugin's source folder there).
#ifndef USPH_SIMD_PATHS_FILE
#error "define USPH_SIMD_PATHS_FILE (the loop file, in quotes) before including <usph/simd_paths.inc>"
#endif
#include <usph/simd.hpp>

namespace scalar_path {
using S = usph::simd::Scalar;
#include USPH_SIMD_PATHS_FILE
}  // namespace scalar_path
#if USPH_SIMD_X86
USPH_SIMD_AVX2_BEGIN
namespace avx2_path {
using S = usph::simd::Avx2;
#include USPH_SIMD_PATHS_FILE
}  // namespace avx2_path
USPH_SIMD_END
USPH_SIMD_AVX512_BEGIN
namespace avx512_path {
using S = usph::simd::Avx512;
#include USPH_SIMD_PATHS_FILE
}  // namespace avx512_path
USPH_SIMD_END
#endif
#undef USPH_SIMD_PATHS_FILE

#ifndef USPH_SIMD_PICK
#if USPH_SIMD_X86
#define USPH_SIMD_PICK_AT(level, name) \
  ::usph::simd::pick((level), &scalar_path::name, &avx2_path::name, &avx512_path::name)
#else
#define USPH_SIMD_PICK_AT(level, name) ((void)(level), &scalar_path::name)
#endif
#define USPH_SIMD_PICK(name) USPH_SIMD_PICK_AT(::usph::simd::best_level(), name)
#endif
