/// @file
/// Geometric remapping of 8-bit images through a precomputed table (rectification,
/// undistortion): the table is built once at set-up, each frame is only a gather and a blend.
///
/// For every destination pixel the table holds the top-left corner (x0, y0) of the 2x2 source
/// block and the bilinear weights of the sub-pixel position, quantised to 1/64 pixel
/// (6 fraction bits, as OpenCV's fixed-point remap quantises to 1/32). The blend is exact
/// integer arithmetic (detail/remap_scalar.hpp states it), so every SIMD backend gives the
/// scalar result bit for bit. Destination pixels whose source position lies outside
/// [0, w-1] x [0, h-1] are written as 0.
///
/// `remap()` never allocates; `remap_table::build` allocates the table (6 bytes per pixel).
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <type_traits>
#include <vector>

#include "quadnav/core/status.hpp"
#include "quadnav/image/detail/remap_avx2.hpp"
#include "quadnav/image/detail/remap_neon.hpp"
#include "quadnav/image/detail/remap_scalar.hpp"
#include "quadnav/image/detail/remap_sse.hpp"
#include "quadnav/image/view.hpp"
#include "quadnav/simd/backend.hpp"

namespace quadnav::image {

/// Sub-pixel resolution of remap tables: positions are rounded to 1/remap_subpixel pixel.
inline constexpr int remap_subpixel = detail::remap_one;

/// A precomputed coordinate and weight table for `remap()`, tied to a source size (any stride).
class remap_table {
 public:
  remap_table() = default;

  /// Builds the table for a `dst_width` x `dst_height` output from a `src_width` x
  /// `src_height` source. `map(u, v, x, y)` gives, for destination pixel centre (u, v), the
  /// source position (x, y) in pixels (pixel centres at integers) and returns false when there
  /// is none. Positions outside [0, w-1] x [0, h-1] or not finite give 0 pixels.
  /// Preconditions (else a status): sizes >= 2 (source) / >= 1 (destination), <= 32767.
  /// Allocates (set-up only).
  template <class MapFn>
  static expected<remap_table> build(int dst_width, int dst_height, int src_width, int src_height,
                                     MapFn&& map) {
    if (src_width < 2 || src_height < 2 || dst_width < 1 || dst_height < 1) {
      return status(errc::bad_size, "remap_table: source must be >= 2x2, destination >= 1x1");
    }
    if (src_width > 32767 || src_height > 32767 || dst_width > 32767 || dst_height > 32767) {
      return status(errc::bad_size, "remap_table: images wider or taller than 32767 pixels");
    }
    remap_table t;
    t.dst_w_ = dst_width;
    t.dst_h_ = dst_height;
    t.src_w_ = src_width;
    t.src_h_ = src_height;
    const std::size_t n =
        static_cast<std::size_t>(dst_width) * static_cast<std::size_t>(dst_height);
    t.x0_.assign(n, 0);
    t.y0_.assign(n, 0);
    t.wx_.assign(2 * n, 0);
    t.wy_.assign(2 * n, 0);
    std::size_t i = 0;
    for (int v = 0; v < dst_height; ++v) {
      for (int u = 0; u < dst_width; ++u, ++i) {
        double x = 0.0, y = 0.0;
        if (!map(u, v, x, y)) continue;
        t.set(i, x, y);
      }
    }
    return t;
  }

  /// Builds the table from per-pixel float maps (row-major, dst_width * dst_height entries
  /// each, like OpenCV's CV_32FC1 map pair); NaN marks pixels without a source.
  static expected<remap_table> from_maps(const float* map_x, const float* map_y, int dst_width,
                                         int dst_height, int src_width, int src_height) {
    if (map_x == nullptr || map_y == nullptr) {
      return status(errc::null_pointer, "remap_table: null map");
    }
    return build(
        dst_width, dst_height, src_width, src_height, [&](int u, int v, double& x, double& y) {
          const std::size_t k = static_cast<std::size_t>(v) * static_cast<std::size_t>(dst_width) +
                                static_cast<std::size_t>(u);
          x = static_cast<double>(map_x[k]);
          y = static_cast<double>(map_y[k]);
          return true;
        });
  }

  int dst_width() const noexcept { return dst_w_; }
  int dst_height() const noexcept { return dst_h_; }
  int src_width() const noexcept { return src_w_; }
  int src_height() const noexcept { return src_h_; }
  bool empty() const noexcept { return x0_.empty(); }
  /// Number of destination pixels that have a source position.
  std::size_t valid_count() const noexcept {
    std::size_t c = 0;
    for (std::size_t i = 0; i < x0_.size(); ++i) c += (wx_[2 * i] | wx_[2 * i + 1]) != 0 ? 1u : 0u;
    return c;
  }
  /// Memory held by the table in bytes.
  std::size_t bytes() const noexcept {
    return x0_.size() * 2 * sizeof(std::int16_t) + wx_.size() * 2;
  }

  // Raw rows, for the kernels (row v starts at index v * dst_width()).
  const std::int16_t* x0() const noexcept { return x0_.data(); }
  const std::int16_t* y0() const noexcept { return y0_.data(); }
  const std::uint8_t* wx() const noexcept { return wx_.data(); }
  const std::uint8_t* wy() const noexcept { return wy_.data(); }

 private:
  void set(std::size_t i, double x, double y) noexcept {
    if (!(std::isfinite(x) && std::isfinite(y))) return;
    const double xs = std::nearbyint(x * remap_subpixel);
    const double ys = std::nearbyint(y * remap_subpixel);
    const double xmax = static_cast<double>(src_w_ - 1) * remap_subpixel;
    const double ymax = static_cast<double>(src_h_ - 1) * remap_subpixel;
    if (!(xs >= 0.0 && xs <= xmax && ys >= 0.0 && ys <= ymax)) return;
    int xi = static_cast<int>(xs), yi = static_cast<int>(ys);
    int ix = xi >> detail::remap_frac_bits, fx = xi & (remap_subpixel - 1);
    int iy = yi >> detail::remap_frac_bits, fy = yi & (remap_subpixel - 1);
    if (ix == src_w_ - 1) {  // the last column: use the block to its left with full weight
      ix -= 1;
      fx = remap_subpixel;
    }
    if (iy == src_h_ - 1) {
      iy -= 1;
      fy = remap_subpixel;
    }
    x0_[i] = static_cast<std::int16_t>(ix);
    y0_[i] = static_cast<std::int16_t>(iy);
    wx_[2 * i] = static_cast<std::uint8_t>(remap_subpixel - fx);
    wx_[2 * i + 1] = static_cast<std::uint8_t>(fx);
    wy_[2 * i] = static_cast<std::uint8_t>(remap_subpixel - fy);
    wy_[2 * i + 1] = static_cast<std::uint8_t>(fy);
  }

  int dst_w_ = 0, dst_h_ = 0, src_w_ = 0, src_h_ = 0;
  std::vector<std::int16_t> x0_, y0_;
  std::vector<std::uint8_t> wx_, wy_;
};

namespace detail {
template <class Backend>
inline void remap_row(Backend, const std::uint8_t* src, std::ptrdiff_t stride, int src_width,
                      const std::int16_t* x0, const std::int16_t* y0, const std::uint8_t* wx,
                      const std::uint8_t* wy, std::uint8_t* out, int n) noexcept {
  static_cast<void>(src_width);
  if constexpr (std::is_same_v<Backend, simd::scalar_t>) {
    remap_row_scalar(src, stride, x0, y0, wx, wy, out, n);
  }
#if QUADNAV_HAS_SSE
  else if constexpr (std::is_same_v<Backend, simd::sse_t>) {
    remap_row_sse(src, stride, x0, y0, wx, wy, out, n);
  }
#endif
#if QUADNAV_HAS_AVX2 && QUADNAV_HAS_SSE
  else if constexpr (std::is_same_v<Backend, simd::avx2_t>) {
    if (src_width >= 4) {
      remap_row_avx2(src, stride, src_width, x0, y0, wx, wy, out, n);
    } else {
      remap_row_sse(src, stride, x0, y0, wx, wy, out, n);
    }
  }
#endif
#if QUADNAV_HAS_NEON
  else if constexpr (std::is_same_v<Backend, simd::neon_t>) {
    remap_row_neon(src, stride, x0, y0, wx, wy, out, n);
  }
#endif
  else {
    static_assert(simd::is_available_v<Backend>, "this SIMD backend is not compiled in");
  }
}
}  // namespace detail

/// Remaps `src` into `dst` through `table`: dst(u, v) = bilinear sample of src at the table's
/// position (0 where there is none). Preconditions (else a status, `dst` untouched): a
/// non-empty table, `src` of the table's source size, `dst` of its destination size, valid
/// strides, no overlap between `src` and `dst` (not in place). Never allocates.
template <class Backend = simd::best_backend>
status remap(const remap_table& table, const_gray8_view src, gray8_view dst) noexcept {
  if (table.empty()) return status(errc::not_initialized, "remap: the table is empty");
  QUADNAV_TRY(src.validate());
  QUADNAV_TRY(const_gray8_view(dst).validate());
  if (src.width() != table.src_width() || src.height() != table.src_height()) {
    return status(errc::bad_size, "remap: the source size differs from the table's");
  }
  if (dst.width() != table.dst_width() || dst.height() != table.dst_height()) {
    return status(errc::bad_size, "remap: the destination size differs from the table's");
  }
  if (src.stride() > (std::ptrdiff_t{1} << 31) / src.height()) {
    return status(errc::bad_stride, "remap: the source spans more than 2 GiB");
  }
  if (overlaps(src, dst)) return status(errc::invalid_argument, "remap: source and output overlap");
  const int w = table.dst_width();
  for (int v = 0; v < table.dst_height(); ++v) {
    const std::size_t k = static_cast<std::size_t>(v) * static_cast<std::size_t>(w);
    detail::remap_row(Backend{}, src.data(), src.stride(), src.width(), table.x0() + k,
                      table.y0() + k, table.wx() + 2 * k, table.wy() + 2 * k, dst.row(v), w);
  }
  return status::success();
}

}  // namespace quadnav::image
