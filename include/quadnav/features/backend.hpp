/// @file
/// The features module's backend set: simd's backends plus AVX-512 where it is compiled in.
///
/// Only the features kernels that carry the time (FAST-9 scores, the 3x3-maxima scan) have
/// AVX-512 code; every other kernel a features backend reaches (pyramid, blur, patch moments,
/// rBRIEF) runs its AVX2 code under `avx512_t`, through `kernel_backend_t`. The other modules
/// keep `simd::best_backend` / `simd::all_backends` unchanged.
#pragma once

#include <tuple>
#include <type_traits>

#include "quadnav/simd/backend.hpp"

namespace quadnav::features {

#if QUADNAV_HAS_AVX512 && QUADNAV_HAS_AVX2 && QUADNAV_HAS_SSE
/// The features module's default backend.
using best_backend = simd::avx512_t;
/// Every backend compiled for the features kernels (the backend-equality tests run over these).
using all_backends = std::tuple<simd::scalar_t, simd::sse_t, simd::avx2_t, simd::avx512_t>;
#else
using best_backend = simd::best_backend;
using all_backends = simd::all_backends;
#endif

/// The backend a kernel without an AVX-512 version runs under features backend `B`: AVX2 for
/// `avx512_t`, `B` itself otherwise.
template <class B>
using kernel_backend_t = std::conditional_t<std::is_same_v<B, simd::avx512_t>, simd::avx2_t, B>;

/// The name of `best_backend`, e.g. "avx512bw".
constexpr const char* best_backend_name() noexcept { return best_backend::name; }

}  // namespace quadnav::features
