/// @file
/// Strict 3x3 local maxima of a FAST score map row (non-maximum suppression, as `cv::FAST` does
/// it): pixel x of `row` is a maximum when its score is non-zero and larger than each of its 8
/// neighbours. Scalar, SSE4.1, AVX2, AVX-512 and NEON scans find exactly the same pixels, in
/// increasing x.
#pragma once

#include <cstdint>
#include <cstring>

#include <type_traits>

#include "quadnav/simd/backend.hpp"

#if QUADNAV_HAS_SSE || QUADNAV_HAS_AVX2 || QUADNAV_HAS_AVX512
#include <immintrin.h>
#endif
#if QUADNAV_HAS_NEON
#include <arm_neon.h>
#endif

namespace quadnav::features::detail {

/// Whether x of `row` is a strict 3x3 maximum (`up`, `dn`: the rows above and below).
inline bool is_strict_max3x3(const std::uint8_t* up, const std::uint8_t* row,
                             const std::uint8_t* dn, int x) noexcept {
  const int s = row[x];
  return s != 0 && s > row[x - 1] && s > row[x + 1] && s > up[x - 1] && s > up[x] &&
         s > up[x + 1] && s > dn[x - 1] && s > dn[x] && s > dn[x + 1];
}

/// Calls `emit(x)` for every strict 3x3 maximum x in [x0, x1), in increasing x. Reads columns
/// [x0 - 1, x1 + 1) of the three rows (and, for the SIMD backends, nothing beyond: the last
/// vector is moved back to end at x1). Never allocates.
template <class Backend, class Emit>
inline void scan_maxima_row(const std::uint8_t* up, const std::uint8_t* row, const std::uint8_t* dn,
                            int x0, int x1, Emit&& emit) noexcept {
  int x = x0;
#if QUADNAV_HAS_AVX512 && QUADNAV_HAS_AVX2
  if constexpr (std::is_same_v<Backend, simd::avx512_t>) {
    // 64 pixels per step; the comparison mask is the bit set directly.
    auto bits_at = [&](int b) -> std::uint64_t {
      auto ld = [b](const std::uint8_t* q) {
        return _mm512_loadu_si512(static_cast<const void*>(q + b));
      };
      const __m512i sv = ld(row);
      __m512i m = _mm512_max_epu8(ld(row - 1), ld(row + 1));
      m = _mm512_max_epu8(m, _mm512_max_epu8(ld(up - 1), ld(up)));
      m = _mm512_max_epu8(m, _mm512_max_epu8(ld(up + 1), ld(dn - 1)));
      m = _mm512_max_epu8(m, _mm512_max_epu8(ld(dn), ld(dn + 1)));
      return static_cast<std::uint64_t>(_mm512_cmpgt_epu8_mask(sv, m));  // sv > m implies sv != 0
    };
    auto drain = [&](int base, std::uint64_t bits) {
      while (bits != 0) {
        emit(base + __builtin_ctzll(bits));
        bits &= bits - 1;
      }
    };
    if (x1 - x0 < 64) return scan_maxima_row<simd::avx2_t>(up, row, dn, x0, x1, emit);
    for (; x + 64 <= x1; x += 64) drain(x, bits_at(x));
    // The last vector ends at x1; its first 64 - (x1 - x) pixels were already scanned.
    if (x < x1) drain(x, bits_at(x1 - 64) >> (64 - (x1 - x)));
    return;
  }
#endif
#if QUADNAV_HAS_AVX2
  if constexpr (std::is_same_v<Backend, simd::avx2_t>) {
    auto bits_at = [&](int b) -> std::uint32_t {
      auto ld = [b](const std::uint8_t* q) {
        return _mm256_loadu_si256(reinterpret_cast<const __m256i*>(q + b));
      };
      const __m256i sv = ld(row);
      __m256i m = _mm256_max_epu8(ld(row - 1), ld(row + 1));
      m = _mm256_max_epu8(m, _mm256_max_epu8(ld(up - 1), ld(up)));
      m = _mm256_max_epu8(m, _mm256_max_epu8(ld(up + 1), ld(dn - 1)));
      m = _mm256_max_epu8(m, _mm256_max_epu8(ld(dn), ld(dn + 1)));
      // sv > m  <=>  max(sv, m) != m; sv > m implies sv != 0.
      const __m256i le = _mm256_cmpeq_epi8(_mm256_max_epu8(sv, m), m);
      return ~static_cast<std::uint32_t>(_mm256_movemask_epi8(le));
    };
    auto drain = [&](int base, std::uint32_t bits) {
      while (bits != 0) {
        emit(base + __builtin_ctz(bits));
        bits &= bits - 1;
      }
    };
    auto drain64 = [&](int base, std::uint64_t bits) {
      while (bits != 0) {
        emit(base + __builtin_ctzll(bits));
        bits &= bits - 1;
      }
    };
    for (; x + 64 <= x1; x += 64)
      drain64(x, bits_at(x) | static_cast<std::uint64_t>(bits_at(x + 32)) << 32);
    for (; x + 32 <= x1; x += 32) drain(x, bits_at(x));
    if (x < x1 && x1 - x0 >= 32) {
      // The last vector ends at x1; its first 32 - (x1 - x) pixels were already scanned.
      drain(x, bits_at(x1 - 32) >> (32 - (x1 - x)));
      return;
    }
  }
#endif
#if QUADNAV_HAS_SSE
  if constexpr (std::is_same_v<Backend, simd::sse_t>) {
    auto bits_at = [&](int b) -> std::uint32_t {
      auto ld = [b](const std::uint8_t* q) {
        return _mm_loadu_si128(reinterpret_cast<const __m128i*>(q + b));
      };
      const __m128i sv = ld(row);
      __m128i m = _mm_max_epu8(ld(row - 1), ld(row + 1));
      m = _mm_max_epu8(m, _mm_max_epu8(ld(up - 1), ld(up)));
      m = _mm_max_epu8(m, _mm_max_epu8(ld(up + 1), ld(dn - 1)));
      m = _mm_max_epu8(m, _mm_max_epu8(ld(dn), ld(dn + 1)));
      const __m128i le = _mm_cmpeq_epi8(_mm_max_epu8(sv, m), m);
      return ~static_cast<std::uint32_t>(_mm_movemask_epi8(le)) & 0xFFFFu;
    };
    auto drain = [&](int base, std::uint64_t bits) {
      while (bits != 0) {
        emit(base + __builtin_ctzll(bits));
        bits &= bits - 1;
      }
    };
    for (; x + 64 <= x1; x += 64)
      drain(x, bits_at(x) | static_cast<std::uint64_t>(bits_at(x + 16)) << 16 |
                   static_cast<std::uint64_t>(bits_at(x + 32)) << 32 |
                   static_cast<std::uint64_t>(bits_at(x + 48)) << 48);
    for (; x + 16 <= x1; x += 16) drain(x, bits_at(x));
    if (x < x1 && x1 - x0 >= 16) {
      drain(x, bits_at(x1 - 16) >> (16 - (x1 - x)));
      return;
    }
  }
#endif
#if QUADNAV_HAS_NEON
  if constexpr (std::is_same_v<Backend, simd::neon_t>) {
    // 4 bits per pixel (a narrowing shift of the 16 comparison bytes), 64 bits per 16 pixels.
    auto bits_at = [&](int b) -> std::uint64_t {
      const uint8x16_t sv = vld1q_u8(row + b);
      uint8x16_t m = vmaxq_u8(vld1q_u8(row + b - 1), vld1q_u8(row + b + 1));
      m = vmaxq_u8(m, vmaxq_u8(vld1q_u8(up + b - 1), vld1q_u8(up + b)));
      m = vmaxq_u8(m, vmaxq_u8(vld1q_u8(up + b + 1), vld1q_u8(dn + b - 1)));
      m = vmaxq_u8(m, vmaxq_u8(vld1q_u8(dn + b), vld1q_u8(dn + b + 1)));
      const uint8x16_t gt = vcgtq_u8(sv, m);
      const uint8x8_t nib = vshrn_n_u16(vreinterpretq_u16_u8(gt), 4);
      return vget_lane_u64(vreinterpret_u64_u8(nib), 0) & 0x1111111111111111ull;
    };
    auto drain = [&](int base, std::uint64_t bits) {
      while (bits != 0) {
        emit(base + (__builtin_ctzll(bits) >> 2));
        bits &= bits - 1;
      }
    };
    for (; x + 16 <= x1; x += 16) drain(x, bits_at(x));
    if (x < x1 && x1 - x0 >= 16) {
      drain(x, bits_at(x1 - 16) >> (4 * (16 - (x1 - x))));
      return;
    }
  }
#endif
  // Blocks of 64 pixels: a branch-free pass (the largest neighbour m of each pixel, and the
  // byte min(max(s, m) - m, 1), which is 1 exactly when s > m; compilers vectorise it), then
  // the emits in increasing x. s > m implies s != 0.
  constexpr int block = 64;
  std::uint8_t is_max[block];
  for (; x < x1; x += block) {
    const int n = x1 - x < block ? x1 - x : block;
    const std::uint8_t* const u = up + x;
    const std::uint8_t* const r = row + x;
    const std::uint8_t* const d = dn + x;
    for (int i = 0; i < n; ++i) {
      auto mx = [](std::uint8_t a, std::uint8_t b) { return a > b ? a : b; };
      const std::uint8_t m = mx(mx(mx(r[i - 1], r[i + 1]), mx(u[i - 1], u[i])),
                                mx(mx(u[i + 1], d[i - 1]), mx(d[i], d[i + 1])));
      const std::uint8_t s = r[i];
      const auto gt = static_cast<std::uint8_t>(mx(s, m) - m);
      is_max[i] = gt < 1 ? gt : std::uint8_t{1};
    }
    for (int i = 0; i < n; ++i) {
      if (i + 8 <= n) {
        std::uint64_t word;
        std::memcpy(&word, is_max + i, 8);
        if (word == 0) {
          i += 7;
          continue;
        }
      }
      if (is_max[i] != 0) emit(x + i);
    }
  }
}

}  // namespace quadnav::features::detail
