// usph SIMD layer for plugins — header only, compiled into the plugin, never across the ABI.
//
// A vector loop is written once against a backend `S` and compiled for each instruction set:
//
//   usph::simd::Scalar  width 1, portable C++ (the reference path)
//   usph::simd::Avx2    width 8, AVX2 + FMA          (x86-64, GCC)
//   usph::simd::Avx512  width 16, AVX-512 F/DQ/BW/VL (x86-64, GCC)
//
// Put the loop in a file without include guard and let usph/simd_paths.inc compile it once per
// backend, inside namespaces that define S, between the backend's BEGIN and END macros (they
// switch the instruction set for the functions defined in between, so nothing else in the
// plugin, nor any library code it shares with the scalar path, is compiled for a newer
// processor):
//
//   #define USPH_SIMD_PATHS_FILE "loops.inc"
//   #include <usph/simd_paths.inc>   // scalar_path::, avx2_path::, avx512_path::
//   ... static const auto loop = USPH_SIMD_PICK(my_loop);
//
// USPH_SIMD_PICK chooses at run time with usph::simd::best_level(). The environment variable USPH_SIMD
// (portable, avx2, avx512f) caps the choice, so tests can compare every path on one machine.
// No path needs -ffast-math: the vector paths reassociate only the sums they are written to
// split by lane, and fuse multiply-adds where the code says fma; results agree with the
// scalar path within round-off.
#pragma once

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>

#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__)
#define USPH_SIMD_X86 1
#include <immintrin.h>
#else
#define USPH_SIMD_X86 0
#endif

namespace usph::simd {

enum class Level { portable = 0, avx2 = 1, avx512 = 2 };

// The widest backend this processor runs, capped by USPH_SIMD.
inline Level best_level() {
  unsigned cap = 2;
  if (const char* env = std::getenv("USPH_SIMD")) {
    if (std::strcmp(env, "portable") == 0) cap = 0;
    else if (std::strcmp(env, "avx2") == 0) cap = 1;
  }
#if USPH_SIMD_X86
  __builtin_cpu_init();
  if (cap >= 2 && __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512dq") &&
      __builtin_cpu_supports("avx512bw") && __builtin_cpu_supports("avx512vl"))
    return Level::avx512;
  if (cap >= 1 && __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma")) return Level::avx2;
#endif
  (void)cap;
  return Level::portable;
}

// The function of the path for `level`: scalar, AVX2 or AVX-512 (USPH_SIMD_PICK_AT and
// USPH_SIMD_PICK of usph/simd_paths.inc pass all three).
template <class F>
F pick(Level level, F scalar, [[maybe_unused]] F avx2, [[maybe_unused]] F avx512) {
  switch (level) {
    case Level::avx512: return avx512;
    case Level::avx2: return avx2;
    default: return scalar;
  }
}

inline const char* level_name(Level level) {
  switch (level) {
    case Level::avx512: return "avx512f";
    case Level::avx2: return "avx2";
    default: return "portable";
  }
}

// Width 1: plain floats. The reference the vector backends are checked against.
struct Scalar {
  static constexpr uint32_t width = 1;
  using F = float;
  using M = bool;
  static F load(const float* p) { return *p; }
  static F loadu(const float* p) { return *p; }
  static void store(float* p, F v) { *p = v; }
  static F set1(float x) { return x; }
  static F zero() { return 0.0f; }
  static F fma(F a, F b, F c) { return a * b + c; }
  static F sqrt(F a) { return std::sqrt(a); }
  // 1 / a and 1 / sqrt(a): exact here; the vector backends refine the processor's estimate
  // with one Newton step (within 2 ulp; a must be > 0 and finite).
  static F rcp(F a) { return 1.0f / a; }
  static F rsqrt(F a) { return 1.0f / std::sqrt(a); }
  static F min(F a, F b) { return b < a ? b : a; }
  static F max(F a, F b) { return a < b ? b : a; }
  static M lt(F a, F b) { return a < b; }
  static M le(F a, F b) { return a <= b; }
  static M gt(F a, F b) { return a > b; }
  static M both(M a, M b) { return a && b; }
  static F select(M m, F a, F b) { return m ? a : b; }
  static float sum(F a) { return a; }
  // The smallest and largest lane, and whether some lane is NaN (min_of and max_of skip it).
  static float min_of(F a) { return a; }
  static float max_of(F a) { return a; }
  static bool any_nan(F a) { return a != a; }
  static F gather(const float* base, const uint32_t* index) { return base[*index]; }
  // true when a candidate at squared distance r2 lies beyond `limit`: the scalar path may skip
  // it (what a far candidate adds is exactly 0); vector paths never skip (always false).
  static bool beyond(F r2, float limit) { return !(r2 < limit); }
};

}  // namespace usph::simd

#if USPH_SIMD_X86
#define USPH_SIMD_AVX2_BEGIN _Pragma("GCC push_options") _Pragma("GCC target(\"avx2,fma,bmi,bmi2,popcnt\")")
#define USPH_SIMD_AVX512_BEGIN \
  _Pragma("GCC push_options") _Pragma("GCC target(\"avx512f,avx512dq,avx512bw,avx512vl,avx2,fma,bmi,bmi2,popcnt\")")
#define USPH_SIMD_END _Pragma("GCC pop_options")

USPH_SIMD_AVX2_BEGIN
namespace usph::simd {
struct Avx2 {
  static constexpr uint32_t width = 8;
  using F = __m256;
  using M = __m256;  // all-ones lanes
  static F load(const float* p) { return _mm256_load_ps(p); }
  static F loadu(const float* p) { return _mm256_loadu_ps(p); }
  static void store(float* p, F v) { _mm256_storeu_ps(p, v); }
  static F set1(float x) { return _mm256_set1_ps(x); }
  static F zero() { return _mm256_setzero_ps(); }
  static F fma(F a, F b, F c) { return _mm256_fmadd_ps(a, b, c); }
  static F sqrt(F a) { return _mm256_sqrt_ps(a); }
  static F rcp(F a) {
    const F y = _mm256_rcp_ps(a);
    return _mm256_fmadd_ps(y, _mm256_fnmadd_ps(a, y, _mm256_set1_ps(1.0f)), y);
  }
  static F rsqrt(F a) {
    const F y = _mm256_rsqrt_ps(a);
    const F half_ay = _mm256_mul_ps(_mm256_mul_ps(_mm256_set1_ps(0.5f), a), y);
    return _mm256_mul_ps(y, _mm256_fnmadd_ps(half_ay, y, _mm256_set1_ps(1.5f)));
  }
  static F min(F a, F b) { return _mm256_min_ps(a, b); }
  static F max(F a, F b) { return _mm256_max_ps(a, b); }
  static M lt(F a, F b) { return _mm256_cmp_ps(a, b, _CMP_LT_OQ); }
  static M le(F a, F b) { return _mm256_cmp_ps(a, b, _CMP_LE_OQ); }
  static M gt(F a, F b) { return _mm256_cmp_ps(a, b, _CMP_GT_OQ); }
  static M both(M a, M b) { return _mm256_and_ps(a, b); }
  static F select(M m, F a, F b) { return _mm256_blendv_ps(b, a, m); }
  static float sum(F a) {
    const __m128 s = _mm_add_ps(_mm256_castps256_ps128(a), _mm256_extractf128_ps(a, 1));
    const __m128 t = _mm_add_ps(s, _mm_movehl_ps(s, s));
    return _mm_cvtss_f32(_mm_add_ss(t, _mm_movehdup_ps(t)));
  }
  static float min_of(F a) {
    const __m128 s = _mm_min_ps(_mm256_castps256_ps128(a), _mm256_extractf128_ps(a, 1));
    const __m128 t = _mm_min_ps(s, _mm_movehl_ps(s, s));
    return _mm_cvtss_f32(_mm_min_ss(t, _mm_movehdup_ps(t)));
  }
  static float max_of(F a) {
    const __m128 s = _mm_max_ps(_mm256_castps256_ps128(a), _mm256_extractf128_ps(a, 1));
    const __m128 t = _mm_max_ps(s, _mm_movehl_ps(s, s));
    return _mm_cvtss_f32(_mm_max_ss(t, _mm_movehdup_ps(t)));
  }
  static bool any_nan(F a) { return _mm256_movemask_ps(_mm256_cmp_ps(a, a, _CMP_UNORD_Q)) != 0; }
  static F gather(const float* base, const uint32_t* index) {
    return _mm256_i32gather_ps(base, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(index)), 4);
  }
  static constexpr bool beyond(F, float) { return false; }
};
}  // namespace usph::simd
USPH_SIMD_END

USPH_SIMD_AVX512_BEGIN
namespace usph::simd {
struct Avx512 {
  static constexpr uint32_t width = 16;
  using F = __m512;
  using M = __mmask16;
  static F load(const float* p) { return _mm512_load_ps(p); }
  static F loadu(const float* p) { return _mm512_loadu_ps(p); }
  static void store(float* p, F v) { _mm512_storeu_ps(p, v); }
  static F set1(float x) { return _mm512_set1_ps(x); }
  static F zero() { return _mm512_setzero_ps(); }
  static F fma(F a, F b, F c) { return _mm512_fmadd_ps(a, b, c); }
  static F sqrt(F a) { return _mm512_sqrt_ps(a); }
  static F rcp(F a) {
    const F y = _mm512_rcp14_ps(a);
    return _mm512_fmadd_ps(y, _mm512_fnmadd_ps(a, y, _mm512_set1_ps(1.0f)), y);
  }
  static F rsqrt(F a) {
    const F y = _mm512_rsqrt14_ps(a);
    const F half_ay = _mm512_mul_ps(_mm512_mul_ps(_mm512_set1_ps(0.5f), a), y);
    return _mm512_mul_ps(y, _mm512_fnmadd_ps(half_ay, y, _mm512_set1_ps(1.5f)));
  }
  static F min(F a, F b) { return _mm512_min_ps(a, b); }
  static F max(F a, F b) { return _mm512_max_ps(a, b); }
  static M lt(F a, F b) { return _mm512_cmp_ps_mask(a, b, _CMP_LT_OQ); }
  static M le(F a, F b) { return _mm512_cmp_ps_mask(a, b, _CMP_LE_OQ); }
  static M gt(F a, F b) { return _mm512_cmp_ps_mask(a, b, _CMP_GT_OQ); }
  static M both(M a, M b) { return static_cast<M>(a & b); }
  static F select(M m, F a, F b) { return _mm512_mask_blend_ps(m, b, a); }
  static float sum(F a) { return _mm512_reduce_add_ps(a); }
  static float min_of(F a) { return _mm512_reduce_min_ps(a); }
  static float max_of(F a) { return _mm512_reduce_max_ps(a); }
  static bool any_nan(F a) { return _mm512_cmp_ps_mask(a, a, _CMP_UNORD_Q) != 0; }
  static F gather(const float* base, const uint32_t* index) {
    return _mm512_i32gather_ps(_mm512_loadu_si512(index), base, 4);
  }
  static constexpr bool beyond(F, float) { return false; }
};
}  // namespace usph::simd
USPH_SIMD_END
#else
#define USPH_SIMD_AVX2_BEGIN
#define USPH_SIMD_AVX512_BEGIN
#define USPH_SIMD_END
#endif
