/// @file
/// Bilinear downscale of 8-bit images with precomputed coordinate and weight tables.
///
/// The mapping is OpenCV's INTER_LINEAR one (pixel centres aligned): for output x,
/// `fx = (x + 0.5) * sw / dw - 0.5`, `x0 = floor(fx)`, clamped to the image, and the weight of the
/// right neighbour is `round(128 * (fx - x0))` (Q7). Rows are done the same way, and the result is
/// `(sum of the four Q7 x Q7 products + 2^13) >> 14`. The fixed point makes every backend
/// (scalar, SSE4.1, AVX2, NEON) produce exactly the scalar result; against `cv::resize`
/// (INTER_LINEAR, Q11 weights) pixels differ by at most 1 or 2 grey levels.
///
/// Horizontal passes are cached per source row, so each source row is filtered once.
#pragma once

#include <cmath>
#include <cstdint>
#include <vector>

#include "quadnav/core/status.hpp"
#include "quadnav/image/detail/resize_avx2.hpp"
#include "quadnav/image/detail/resize_neon.hpp"
#include "quadnav/image/detail/resize_scalar.hpp"
#include "quadnav/image/detail/resize_sse.hpp"
#include "quadnav/image/view.hpp"
#include "quadnav/simd/backend.hpp"

namespace quadnav::image {

/// Tables and two row buffers for one (source size, destination size) pair.
///
/// `prepare` allocates (set-up time); `run` never allocates.
class bilinear_resizer {
 public:
  bilinear_resizer() = default;

  /// Builds the tables for `src_w` x `src_h` -> `dst_w` x `dst_h`. Requires
  /// 2 <= dst <= src in both directions and src no more than 1.75 times dst (a pyramid step;
  /// larger steps would alias and break the 16-byte source window of the SIMD rows).
  status prepare(int src_w, int src_h, int dst_w, int dst_h) {
    if (src_w < 2 || src_h < 2 || dst_w < 2 || dst_h < 2)
      return status(errc::bad_size, "bilinear resize needs at least 2x2 pixels on both sides");
    if (dst_w > src_w || dst_h > src_h)
      return status(errc::invalid_argument, "bilinear_resizer only downscales");
    if (4 * src_w > 7 * dst_w || 4 * src_h > 7 * dst_h)
      return status(errc::invalid_argument, "bilinear_resizer downscales by at most 1.75");
    src_w_ = src_w;
    src_h_ = src_h;
    dst_w_ = dst_w;
    dst_h_ = dst_h;
    x0_.assign(static_cast<std::size_t>(dst_w), 0);
    w0_.assign(static_cast<std::size_t>(dst_w) + 16, 0);
    w1_.assign(static_cast<std::size_t>(dst_w) + 16, 0);
    y0_.assign(static_cast<std::size_t>(dst_h), 0);
    wy_.assign(static_cast<std::size_t>(dst_h), 0);
    const double sx = static_cast<double>(src_w) / dst_w;
    const double sy = static_cast<double>(src_h) / dst_h;
    for (int x = 0; x < dst_w; ++x) {
      int i0 = 0;
      int a = 0;
      map(x, sx, src_w, i0, a);
      x0_[static_cast<std::size_t>(x)] = i0;
      w0_[static_cast<std::size_t>(x)] = static_cast<std::int16_t>(128 - a);
      w1_[static_cast<std::size_t>(x)] = static_cast<std::int16_t>(a);
    }
    for (int y = 0; y < dst_h; ++y) {
      int i0 = 0;
      int a = 0;
      map(y, sy, src_h, i0, a);
      y0_[static_cast<std::size_t>(y)] = i0;
      wy_[static_cast<std::size_t>(y)] = static_cast<std::int16_t>(a);
    }
    // SIMD blocks of 8 outputs whose 16-byte window [base, base + 16) lies inside the row.
    nblocks_ = 0;
    bases_.clear();
    masks_.clear();
    for (int b = 0; 8 * b + 8 <= dst_w; ++b) {
      const int base = x0_[static_cast<std::size_t>(8 * b)];
      if (base + 16 > src_w || x0_[static_cast<std::size_t>(8 * b + 7)] + 1 - base > 15) break;
      bases_.push_back(base);
      for (int half = 0; half < 2; ++half) {
        for (int i = 0; i < 8; ++i) {
          const int off = x0_[static_cast<std::size_t>(8 * b + i)] + half - base;
          masks_.push_back(static_cast<std::uint8_t>(off));
          masks_.push_back(0x80);  // zero high byte: the pixel as a 16-bit lane
        }
      }
      ++nblocks_;
    }
    rows_[0].assign(static_cast<std::size_t>(dst_w) + 32, 0);
    rows_[1].assign(static_cast<std::size_t>(dst_w) + 32, 0);
    return status::success();
  }

  int src_width() const noexcept { return src_w_; }
  int src_height() const noexcept { return src_h_; }
  int dst_width() const noexcept { return dst_w_; }
  int dst_height() const noexcept { return dst_h_; }

  /// Resizes `src` into `dst` with backend `Backend`. Sizes must equal the prepared ones; the
  /// views must not overlap. Never allocates.
  template <class Backend = simd::best_backend>
  status run(const_gray8_view src, gray8_view dst) noexcept {
    static_assert(simd::is_available_v<Backend>, "backend not compiled in");
    QUADNAV_TRY(src.validate());
    QUADNAV_TRY(const_gray8_view(dst).validate());
    if (src_w_ == 0)
      return status(errc::not_initialized, "bilinear_resizer::prepare was not called");
    if (src.width() != src_w_ || src.height() != src_h_ || dst.width() != dst_w_ ||
        dst.height() != dst_h_)
      return status(errc::bad_size, "image sizes differ from the prepared resize");
    if (overlaps(src, dst))
      return status(errc::invalid_argument, "resize input and output overlap");
    int cached[2] = {-1, -1};  // source row held by each buffer; row r lives in buffer r % 2
    for (int y = 0; y < dst_h_; ++y) {
      const int r0 = y0_[static_cast<std::size_t>(y)];
      const int a = wy_[static_cast<std::size_t>(y)];
      for (int r = r0; r <= r0 + 1; ++r) {
        const int slot = r & 1;
        if (cached[slot] != r) {
          filter_row<Backend>(src.row(r), rows_[slot].data());
          cached[slot] = r;
        }
      }
      vertical<Backend>(rows_[r0 & 1].data(), rows_[(r0 + 1) & 1].data(), 128 - a, a, dst.row(y));
    }
    return status::success();
  }

 private:
  // Source coordinate of destination index i, clamped so that i0 + 1 is always inside.
  static void map(int i, double scale, int src_n, int& i0, int& a) {
    const double f = (i + 0.5) * scale - 0.5;
    int s = static_cast<int>(std::floor(f));
    double frac = f - s;
    if (s < 0) {
      s = 0;
      frac = 0.0;
    }
    a = static_cast<int>(std::lround(frac * 128.0));
    if (a == 128) {
      ++s;
      a = 0;
    }
    if (s >= src_n - 1) {  // the last pixel: weight on the right neighbour of its left one
      s = src_n - 2;
      a = 128;
    }
    i0 = s;
  }

  template <class Backend>
  void filter_row(const std::uint8_t* src, std::int16_t* h) const noexcept {
#if QUADNAV_HAS_AVX2 && QUADNAV_HAS_SSE
    if constexpr (std::is_same_v<Backend, simd::avx2_t>) {
      detail::resize_h_avx2(src, x0_.data(), w0_.data(), w1_.data(), bases_.data(), masks_.data(),
                            nblocks_, h, dst_w_);
      return;
    }
#endif
#if QUADNAV_HAS_SSE
    if constexpr (std::is_same_v<Backend, simd::sse_t>) {
      detail::resize_h_sse(src, x0_.data(), w0_.data(), w1_.data(), bases_.data(), masks_.data(),
                           nblocks_, h, dst_w_);
      return;
    }
#endif
#if QUADNAV_HAS_NEON
    if constexpr (std::is_same_v<Backend, simd::neon_t>) {
      detail::resize_h_neon(src, x0_.data(), w0_.data(), w1_.data(), bases_.data(), masks_.data(),
                            nblocks_, h, dst_w_);
      return;
    }
#endif
    detail::resize_h_scalar(src, x0_.data(), w0_.data(), w1_.data(), h, 0, dst_w_);
  }

  template <class Backend>
  void vertical(const std::int16_t* h0, const std::int16_t* h1, int wy0, int wy1,
                std::uint8_t* dst) const noexcept {
#if QUADNAV_HAS_AVX2 && QUADNAV_HAS_SSE
    if constexpr (std::is_same_v<Backend, simd::avx2_t>) {
      detail::resize_v_avx2(h0, h1, wy0, wy1, dst, dst_w_);
      return;
    }
#endif
#if QUADNAV_HAS_SSE
    if constexpr (std::is_same_v<Backend, simd::sse_t>) {
      detail::resize_v_sse(h0, h1, wy0, wy1, dst, dst_w_);
      return;
    }
#endif
#if QUADNAV_HAS_NEON
    if constexpr (std::is_same_v<Backend, simd::neon_t>) {
      detail::resize_v_neon(h0, h1, wy0, wy1, dst, dst_w_);
      return;
    }
#endif
    detail::resize_v_scalar(h0, h1, wy0, wy1, dst, 0, dst_w_);
  }

  int src_w_ = 0, src_h_ = 0, dst_w_ = 0, dst_h_ = 0;
  std::vector<std::int32_t> x0_;
  std::vector<std::int16_t> w0_, w1_;
  std::vector<std::int32_t> y0_;
  std::vector<std::int16_t> wy_;
  std::vector<std::int32_t> bases_;
  std::vector<std::uint8_t> masks_;
  int nblocks_ = 0;
  std::vector<std::int16_t> rows_[2];
};

}  // namespace quadnav::image
