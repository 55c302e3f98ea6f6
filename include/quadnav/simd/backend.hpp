/// @file
/// Compile-time SIMD backend tags.
///
/// Dispatch is static, by the compiler's predefined macros: NEON is baseline on AArch64, and on
/// x86 the SSE (SSSE3/SSE4.1) and AVX2 backends exist when the translation unit is compiled for
/// them (e.g. `-march=native` or `-mavx2`). The AVX-512 tag (`avx512_t`, with
/// `QUADNAV_HAS_AVX512`) exists for the modules that opt in to it; it is not part of
/// `best_backend` / `all_backends`. The scalar backend defines every result; each other
/// backend must equal it bit for bit (integer kernels), which the tests check for every backend in
/// `all_backends`. `QUADNAV_FORCE_SCALAR=1` leaves only the scalar backend.
#pragma once

#include <tuple>
#include <type_traits>

#include "quadnav/config.hpp"

#if !QUADNAV_FORCE_SCALAR
#if defined(__aarch64__) && defined(__ARM_NEON)
#define QUADNAV_HAS_NEON 1
#endif
#if defined(__SSSE3__) && defined(__SSE4_1__)
#define QUADNAV_HAS_SSE 1
#endif
#if defined(__AVX2__)
#define QUADNAV_HAS_AVX2 1
#endif
#if defined(__AVX512F__) && defined(__AVX512BW__) && defined(__AVX512VL__) && defined(__AVX2__)
#define QUADNAV_HAS_AVX512 1
#endif
#endif
#ifndef QUADNAV_HAS_NEON
#define QUADNAV_HAS_NEON 0
#endif
#ifndef QUADNAV_HAS_SSE
#define QUADNAV_HAS_SSE 0
#endif
#ifndef QUADNAV_HAS_AVX2
#define QUADNAV_HAS_AVX2 0
#endif
#ifndef QUADNAV_HAS_AVX512
#define QUADNAV_HAS_AVX512 0
#endif

namespace quadnav::simd {

/// Portable C++: the definition of every kernel's result.
struct scalar_t {
  static constexpr const char* name = "scalar";
  static constexpr int lanes8 = 1;  ///< bytes processed per step
};
/// x86 SSSE3 + SSE4.1, 16-byte vectors.
struct sse_t {
  static constexpr const char* name = "sse4.1";
  static constexpr int lanes8 = 16;
};
/// x86 AVX2, 32-byte vectors.
struct avx2_t {
  static constexpr const char* name = "avx2";
  static constexpr int lanes8 = 32;
};
/// x86 AVX-512 (F + BW + VL), 64-byte vectors. Not in `best_backend` / `all_backends`: only the
/// modules that have AVX-512 kernels opt in (features/backend.hpp); the others keep AVX2.
struct avx512_t {
  static constexpr const char* name = "avx512bw";
  static constexpr int lanes8 = 64;
};
/// AArch64 Advanced SIMD (NEON), 16-byte vectors.
struct neon_t {
  static constexpr const char* name = "neon";
  static constexpr int lanes8 = 16;
};

#if QUADNAV_HAS_NEON
using best_backend = neon_t;
using all_backends = std::tuple<scalar_t, neon_t>;
#elif QUADNAV_HAS_AVX2 && QUADNAV_HAS_SSE
using best_backend = avx2_t;
using all_backends = std::tuple<scalar_t, sse_t, avx2_t>;
#elif QUADNAV_HAS_SSE
using best_backend = sse_t;
using all_backends = std::tuple<scalar_t, sse_t>;
#else
using best_backend = scalar_t;
using all_backends = std::tuple<scalar_t>;
#endif

/// Whether backend `B` is compiled into this translation unit.
template <class B>
inline constexpr bool is_available_v = std::is_same_v<B, scalar_t> ||
                                       (std::is_same_v<B, sse_t> && QUADNAV_HAS_SSE) ||
                                       (std::is_same_v<B, avx2_t> && QUADNAV_HAS_AVX2) ||
                                       (std::is_same_v<B, avx512_t> && QUADNAV_HAS_AVX512) ||
                                       (std::is_same_v<B, neon_t> && QUADNAV_HAS_NEON);

/// The name of the backend that `best_backend` selects, e.g. "neon".
constexpr const char* best_backend_name() noexcept { return best_backend::name; }

/// Names of every compiled backend, space separated (for reports).
constexpr const char* compiled_backends() noexcept {
#if QUADNAV_HAS_NEON
  return "scalar neon";
#elif QUADNAV_HAS_AVX2 && QUADNAV_HAS_SSE
  return "scalar sse4.1 avx2";
#elif QUADNAV_HAS_SSE
  return "scalar sse4.1";
#else
  return "scalar";
#endif
}

}  // namespace quadnav::simd
