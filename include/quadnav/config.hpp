/// @file
/// Build configuration: version, exception detection, optional user profile.
///
/// A project may put a `quadnav_profile.hpp` on its include path to set the `QUADNAV_*` switches
/// in one place (the ETL `etl_profile.h` idiom); it is picked up with `__has_include`.
#pragma once

#if defined(__has_include)
#if __has_include("quadnav_profile.hpp")
#include "quadnav_profile.hpp"
#endif
#endif

#define QUADNAV_VERSION_MAJOR 0
#define QUADNAV_VERSION_MINOR 1
#define QUADNAV_VERSION_PATCH 0
/// Encoded as major * 10000 + minor * 100 + patch.
#define QUADNAV_VERSION \
  (QUADNAV_VERSION_MAJOR * 10000 + QUADNAV_VERSION_MINOR * 100 + QUADNAV_VERSION_PATCH)

/// 1 when the translation unit is compiled with exceptions enabled. The library never throws;
/// this only lets tests and adapters know the mode (fmt's detection).
#if defined(__cpp_exceptions) || defined(__EXCEPTIONS) || defined(_CPPUNWIND)
#define QUADNAV_HAS_EXCEPTIONS 1
#else
#define QUADNAV_HAS_EXCEPTIONS 0
#endif

/// Set to 1 to compile every kernel with its scalar reference only.
#ifndef QUADNAV_FORCE_SCALAR
#define QUADNAV_FORCE_SCALAR 0
#endif

#if defined(__GNUC__) || defined(__clang__)
#define QUADNAV_LIKELY(x) __builtin_expect(!!(x), 1)
#define QUADNAV_UNLIKELY(x) __builtin_expect(!!(x), 0)
#define QUADNAV_RESTRICT __restrict__
#else
#define QUADNAV_LIKELY(x) (x)
#define QUADNAV_UNLIKELY(x) (x)
#define QUADNAV_RESTRICT
#endif

/// Asks for the next loop to be unrolled completely (a loop over a fixed register array: at
/// GCC's -O2 such loops stay rolled and the array lives on the stack).
#if defined(__clang__)
#define QUADNAV_UNROLL _Pragma("unroll")
#elif defined(__GNUC__)
#define QUADNAV_UNROLL _Pragma("GCC unroll 16")
#else
#define QUADNAV_UNROLL
#endif
