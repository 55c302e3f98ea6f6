/// @file
/// The 7x7 Gaussian blur of sigma 2 that ORB applies before rBRIEF, in separable fixed point.
///
/// Taps (Q7, sum 128): 9 17 24 28 24 17 9. Vertical pass first (8-bit rows to 16 bits, exact),
/// then the horizontal pass in 32 bits with one rounding: `(sum + 2^13) >> 14`. Borders are
/// reflected without repeating the edge pixel (OpenCV's BORDER_REFLECT_101). Every backend
/// equals the scalar one bit for bit. Against `cv::GaussianBlur(Size(7, 7), 2, 2)` (whose kernel is
/// Q8 with its own rounding) pixels differ by at most one grey level on most images; docs/features.md
/// gives the measured difference and its effect on descriptors.
#pragma once

#include <algorithm>
#include <cstdint>
#include <vector>

#include "quadnav/core/status.hpp"
#include "quadnav/image/detail/blur_avx2.hpp"
#include "quadnav/image/detail/blur_neon.hpp"
#include "quadnav/image/detail/blur_scalar.hpp"
#include "quadnav/image/detail/blur_sse.hpp"
#include "quadnav/image/view.hpp"
#include "quadnav/simd/backend.hpp"

namespace quadnav::image {

/// A 7x7 sigma-2 Gaussian with its one-row scratch buffer. `prepare` allocates; `run` does not.
class gaussian7_blur {
 public:
  /// Reserves the scratch row for images up to `max_width` pixels wide.
  void prepare(int max_width) {
    if (max_width > max_width_) {
      row_.assign(static_cast<std::size_t>(max_width) + 48, 0);
      max_width_ = max_width;
    }
  }
  int max_width() const noexcept { return max_width_; }

  /// Blurs pixels [x_begin, x_end) of row `y` of `src` into the same pixels of `dst` (the same
  /// values as run() gives there: the kernel reads the 7x7 neighbourhood, reflected at the image
  /// border). Unchecked: the caller guarantees what run() checks, 0 <= y < height and
  /// 0 <= x_begin < x_end <= width. Never allocates.
  template <class Backend = simd::best_backend>
  void row_span(const_gray8_view src, gray8_view dst, int y, int x_begin, int x_end) noexcept {
    const int w = src.width();
    const int h = src.height();
    std::int16_t* v = row_.data() + 8;  // v[-3..-1] and v[w..w+4] hold the reflected border
    const std::uint8_t* r[7];
    // The vertical pass covers [x_begin - 3, x_end + 3) inside the image; the reflected columns
    // outside it are copied from inside.
    const int va = std::max(0, x_begin - 3), vb = std::min(w, x_end + 3);
    for (int k = 0; k < 7; ++k) r[k] = src.row(reflect101(y + k - 3, h)) + va;
    vertical<Backend>(r, v + va, vb - va);
    if (x_begin < 3)
      for (int k = 1; k <= 3; ++k) v[-k] = v[k];
    if (x_end + 3 > w)
      for (int k = 1; k <= 3; ++k) v[w - 1 + k] = v[w - 1 - k];
    // The SIMD rows read one lane past x_end + 2 with weight 0: keep it a defined value.
    v[vb == w ? w + 3 : vb] = 0;
    horizontal<Backend>(v + x_begin, dst.row(y) + x_begin, x_end - x_begin);
  }

  /// Blurs rows [y_begin, y_end) of `src` into the same rows of `dst` (whole image by default).
  /// Requires equal sizes, at least 4x4 pixels, width <= max_width(), and no overlap.
  template <class Backend = simd::best_backend>
  status run(const_gray8_view src, gray8_view dst, int y_begin = 0, int y_end = -1) noexcept {
    static_assert(simd::is_available_v<Backend>, "backend not compiled in");
    QUADNAV_TRY(src.validate(4, 4));
    QUADNAV_TRY(const_gray8_view(dst).validate());
    if (src.width() != dst.width() || src.height() != dst.height())
      return status(errc::bad_size, "blur input and output differ in size");
    if (src.width() > max_width_)
      return status(errc::not_initialized, "gaussian7_blur::prepare was not given this width");
    if (overlaps(src, dst)) return status(errc::invalid_argument, "blur input and output overlap");
    const int w = src.width();
    const int h = src.height();
    if (y_end < 0) y_end = h;
    if (y_begin < 0 || y_begin > y_end || y_end > h)
      return status(errc::invalid_argument, "blur row range outside the image");
    for (int y = y_begin; y < y_end; ++y) row_span<Backend>(src, dst, y, 0, w);
    return status::success();
  }

 private:
  static int reflect101(int i, int n) noexcept {
    if (i < 0) return -i;
    if (i >= n) return 2 * n - 2 - i;
    return i;
  }
  template <class Backend>
  static void vertical(const std::uint8_t* const r[7], std::int16_t* v, int w) noexcept {
#if QUADNAV_HAS_AVX2 && QUADNAV_HAS_SSE
    if constexpr (std::is_same_v<Backend, simd::avx2_t>) return detail::blur_v_avx2(r, v, w);
#endif
#if QUADNAV_HAS_SSE
    if constexpr (std::is_same_v<Backend, simd::sse_t>) return detail::blur_v_sse(r, v, w);
#endif
#if QUADNAV_HAS_NEON
    if constexpr (std::is_same_v<Backend, simd::neon_t>) return detail::blur_v_neon(r, v, w);
#endif
    detail::blur_v_scalar(r, v, 0, w);
  }
  template <class Backend>
  static void horizontal(const std::int16_t* v, std::uint8_t* dst, int w) noexcept {
#if QUADNAV_HAS_AVX2 && QUADNAV_HAS_SSE
    if constexpr (std::is_same_v<Backend, simd::avx2_t>) return detail::blur_h_avx2(v, dst, w);
#endif
#if QUADNAV_HAS_SSE
    if constexpr (std::is_same_v<Backend, simd::sse_t>) return detail::blur_h_sse(v, dst, w);
#endif
#if QUADNAV_HAS_NEON
    if constexpr (std::is_same_v<Backend, simd::neon_t>) return detail::blur_h_neon(v, dst, w);
#endif
    detail::blur_h_scalar(v, dst, 0, w);
  }

  std::vector<std::int16_t> row_;
  int max_width_ = 0;
};

}  // namespace quadnav::image
