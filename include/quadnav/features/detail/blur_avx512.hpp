/// @file
/// The extractor's blur of the rBRIEF windows: image::gaussian7_blur (7x7, sigma 2, Q7 taps,
/// BORDER_REFLECT_101) for every backend, plus AVX-512 rows for `simd::avx512_t` that equal
/// image/detail/blur_scalar.hpp bit for bit (the same sums: 16-bit vertical pass, exact; 32-bit
/// horizontal pass with one rounding). The windows are short runs (48-80 columns), so the rows
/// end with masked loads and stores instead of narrower vectors.
#pragma once

#include <algorithm>
#include <cstdint>
#include <type_traits>
#include <vector>

#include "quadnav/image/blur.hpp"
#include "quadnav/image/detail/blur_scalar.hpp"
#include "quadnav/image/view.hpp"
#include "quadnav/simd/backend.hpp"

#if QUADNAV_HAS_AVX512 && QUADNAV_HAS_AVX2
#include <immintrin.h>
#endif

namespace quadnav::features::detail {

#if QUADNAV_HAS_AVX512 && QUADNAV_HAS_AVX2
/// Vertical pass of `width` pixels: v[x] = sum_k K_k r_k[x] (at most 32640, exact in 16 bits).
/// Reads exactly [r_k, r_k + width) of each row.
inline void blur_v_avx512(const std::uint8_t* const r[7], std::int16_t* v, int width) noexcept {
  using image::detail::gauss7_q7;
  const __m512i k0 = _mm512_set1_epi16(static_cast<short>(gauss7_q7[0]));
  const __m512i k1 = _mm512_set1_epi16(static_cast<short>(gauss7_q7[1]));
  const __m512i k2 = _mm512_set1_epi16(static_cast<short>(gauss7_q7[2]));
  const __m512i k3 = _mm512_set1_epi16(static_cast<short>(gauss7_q7[3]));
  for (int x = 0; x < width; x += 32) {
    const int left = width - x;
    const __mmask32 m = left >= 32 ? ~__mmask32{0} : static_cast<__mmask32>((1u << left) - 1u);
    auto ld = [m, x](const std::uint8_t* p) {
      return _mm512_cvtepu8_epi16(_mm256_maskz_loadu_epi8(m, p + x));
    };
    __m512i s = _mm512_mullo_epi16(ld(r[3]), k0);
    s = _mm512_add_epi16(s, _mm512_mullo_epi16(_mm512_add_epi16(ld(r[2]), ld(r[4])), k1));
    s = _mm512_add_epi16(s, _mm512_mullo_epi16(_mm512_add_epi16(ld(r[1]), ld(r[5])), k2));
    s = _mm512_add_epi16(s, _mm512_mullo_epi16(_mm512_add_epi16(ld(r[0]), ld(r[6])), k3));
    _mm512_mask_storeu_epi16(v + x, m, s);
  }
}

/// Horizontal pass of `width` pixels: dst[x] = (sum_k K_k v[x + k] + 2^13) >> 14. Reads
/// v[-3, width + 68) (the caller pads its row), writes exactly dst[0, width).
inline void blur_h_avx512(const std::int16_t* v, std::uint8_t* dst, int width) noexcept {
  using image::detail::gauss7_q7;
  // Pairs (v[x-3], v[x-2]), (v[x-1], v[x]), (v[x+1], v[x+2]), (v[x+3], v[x+4]) against the taps
  // (9, 17), (24, 28), (24, 17), (9, 0), by madd on interleaved 16-bit lanes.
  const __m512i ka = _mm512_set1_epi32(gauss7_q7[3] | (gauss7_q7[2] << 16));
  const __m512i kb = _mm512_set1_epi32(gauss7_q7[1] | (gauss7_q7[0] << 16));
  const __m512i kc = _mm512_set1_epi32(gauss7_q7[1] | (gauss7_q7[2] << 16));
  const __m512i kd = _mm512_set1_epi32(gauss7_q7[3]);
  const __m512i round = _mm512_set1_epi32(1 << 13);
  const __m512i order = _mm512_set_epi64(7, 5, 3, 1, 6, 4, 2, 0);
  // The shift and the permutation take the zero-masking forms with every lane selected: GCC 12
  // implements the unmasked forms with an `_mm512_undefined_epi32()` pass-through operand, which
  // -Wall -O3 reports as -Wmaybe-uninitialized (GCC bug 105593) once inlined here; with a full
  // mask both compile to the same unmasked vpsrad / vpermq.
  constexpr __mmask16 all16 = 0xFFFF;
  constexpr __mmask8 all8 = 0xFF;
  auto ld = [](const std::int16_t* p) { return _mm512_loadu_si512(static_cast<const void*>(p)); };
  for (int x = 0; x < width; x += 64) {
    __m512i out[2];
    for (int k = 0; k < 2; ++k) {
      const std::int16_t* p = v + x + 32 * k;
      const __m512i a = ld(p - 3), b = ld(p - 2), c = ld(p - 1), d = ld(p), e = ld(p + 1),
                    f = ld(p + 2), g = ld(p + 3), h = ld(p + 4);
      __m512i lo = _mm512_madd_epi16(_mm512_unpacklo_epi16(a, b), ka);
      lo = _mm512_add_epi32(lo, _mm512_madd_epi16(_mm512_unpacklo_epi16(c, d), kb));
      lo = _mm512_add_epi32(lo, _mm512_madd_epi16(_mm512_unpacklo_epi16(e, f), kc));
      lo = _mm512_add_epi32(lo, _mm512_madd_epi16(_mm512_unpacklo_epi16(g, h), kd));
      __m512i hi = _mm512_madd_epi16(_mm512_unpackhi_epi16(a, b), ka);
      hi = _mm512_add_epi32(hi, _mm512_madd_epi16(_mm512_unpackhi_epi16(c, d), kb));
      hi = _mm512_add_epi32(hi, _mm512_madd_epi16(_mm512_unpackhi_epi16(e, f), kc));
      hi = _mm512_add_epi32(hi, _mm512_madd_epi16(_mm512_unpackhi_epi16(g, h), kd));
      lo = _mm512_maskz_srai_epi32(all16, _mm512_add_epi32(lo, round), 14);
      hi = _mm512_maskz_srai_epi32(all16, _mm512_add_epi32(hi, round), 14);
      out[k] = _mm512_packs_epi32(lo, hi);  // in-lane packing restores x order per 128-bit lane
    }
    // packus interleaves the two inputs per 128-bit lane; the 64-bit permutation undoes it.
    const __m512i bytes =
        _mm512_maskz_permutexvar_epi64(all8, order, _mm512_packus_epi16(out[0], out[1]));
    const int left = width - x;
    const __mmask64 m = left >= 64 ? ~__mmask64{0} : (__mmask64{1} << left) - 1u;
    _mm512_mask_storeu_epi8(dst + x, m, bytes);
  }
}
#endif

/// The blur of short row spans that the extractor needs, on backend `Backend`: AVX-512 rows for
/// `simd::avx512_t`, image::gaussian7_blur's rows otherwise. `prepare` allocates; `row_span`
/// does not.
class window_blur {
 public:
  void prepare(int max_width) {
    image_.prepare(max_width);
    if (max_width > max_width_) {
      row_.assign(static_cast<std::size_t>(max_width) + 2 * pad, 0);
      max_width_ = max_width;
    }
  }

  /// Pixels [x_begin, x_end) of row y of `src` into the same pixels of `dst`, the values
  /// image::gaussian7_blur::row_span gives (and the same preconditions).
  template <class Backend>
  void row_span(const_gray8_view src, gray8_view dst, int y, int x_begin, int x_end) noexcept {
#if QUADNAV_HAS_AVX512 && QUADNAV_HAS_AVX2
    if constexpr (std::is_same_v<Backend, simd::avx512_t>) {
      const int w = src.width();
      const int h = src.height();
      std::int16_t* v = row_.data() + pad;
      const std::uint8_t* r[7];
      const int va = std::max(0, x_begin - 3), vb = std::min(w, x_end + 3);
      for (int k = 0; k < 7; ++k) r[k] = src.row(reflect101(y + k - 3, h)) + va;
      blur_v_avx512(r, v + va, vb - va);
      if (x_begin < 3)
        for (int k = 1; k <= 3; ++k) v[-k] = v[k];
      if (x_end + 3 > w)
        for (int k = 1; k <= 3; ++k) v[w - 1 + k] = v[w - 1 - k];
      blur_h_avx512(v + x_begin, dst.row(y) + x_begin, x_end - x_begin);
      return;
    }
#endif
    image_.row_span<Backend>(src, dst, y, x_begin, x_end);
  }

 private:
  static constexpr int pad = 80;  ///< covers the horizontal pass's reads either side
  static int reflect101(int i, int n) noexcept {
    if (i < 0) return -i;
    if (i >= n) return 2 * n - 2 - i;
    return i;
  }
  image::gaussian7_blur image_;
  std::vector<std::int16_t> row_;
  int max_width_ = 0;
};

}  // namespace quadnav::features::detail
