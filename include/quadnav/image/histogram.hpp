/// @file
/// 256-bin histograms of 8-bit images, full or row-subsampled, and the statistics the adaptive
/// gamma corrections need (mean, standard deviation; paper section 2.2, eqs. 1, 2 and 7).
///
/// Every backend runs the same kernel (detail/histogram_scalar.hpp: eight interleaved
/// sub-histograms, 8 bytes per load). x86 SSE/AVX2 and NEON have no scatter-increment, and
/// vector histogram schemes do not beat the interleaved scalar one for 256 bins; the `Backend`
/// parameter keeps the API uniform with the LUT kernels and leaves room for one.
#pragma once

#include <cmath>
#include <cstdint>

#include "quadnav/core/status.hpp"
#include "quadnav/image/detail/histogram_scalar.hpp"
#include "quadnav/image/view.hpp"
#include "quadnav/simd/backend.hpp"

namespace quadnav::image {

/// Counts per gray level plus the number of pixels counted.
struct histogram256 {
  std::uint32_t bins[256];
  std::uint32_t count;

  /// Mean gray level (0..255); 0 for an empty histogram.
  double mean() const noexcept {
    if (count == 0) return 0.0;
    std::uint64_t s = 0;
    for (int k = 0; k < 256; ++k) s += static_cast<std::uint64_t>(k) * bins[k];
    return static_cast<double>(s) / static_cast<double>(count);
  }
  /// Population standard deviation of the gray level (0..127.5); exact integer sums.
  double stddev() const noexcept {
    if (count == 0) return 0.0;
    std::uint64_t s = 0, s2 = 0;
    for (int k = 0; k < 256; ++k) {
      const auto kk = static_cast<std::uint64_t>(k);
      s += kk * bins[k];
      s2 += kk * kk * bins[k];
    }
    const double n = static_cast<double>(count);
    const double m = static_cast<double>(s) / n;
    const double var = static_cast<double>(s2) / n - m * m;
    return var > 0.0 ? std::sqrt(var) : 0.0;
  }
};

/// Scratch for compute_histogram: 8 KiB, so callers on small stacks can keep it in an object.
using histogram_scratch = detail::histogram_accumulator;

/// Histogram of `in`, counting every `row_step`-th row starting at row 0 (1 = every row; every
/// pixel of a counted row is counted). `scratch` is caller-owned working memory.
///
/// Errors (h left unchanged): an invalid view, row_step < 1, more than 2^32 - 1 pixels counted.
/// No allocation.
template <class Backend = simd::best_backend>
inline status compute_histogram(const_gray8_view in, histogram256& h, histogram_scratch& scratch,
                                int row_step = 1) noexcept {
  static_assert(simd::is_available_v<Backend>, "this SIMD backend is not compiled in");
  QUADNAV_TRY(in.validate());
  if (row_step < 1) return status(errc::invalid_argument, "histogram row step must be >= 1");
  const std::uint64_t rows = static_cast<std::uint64_t>((in.height() + row_step - 1) / row_step);
  const std::uint64_t n = rows * static_cast<std::uint64_t>(in.width());
  if (n > 0xFFFFFFFFull) return status(errc::bad_size, "image too large for 32-bit histogram");
  scratch.clear();
  if (in.stride() == in.width() && row_step == 1) {
    scratch.add_row(in.data(), static_cast<std::ptrdiff_t>(in.width()) * in.height());
  } else {
    for (int y = 0; y < in.height(); y += row_step) scratch.add_row(in.row(y), in.width());
  }
  scratch.merge_into(h.bins);
  h.count = static_cast<std::uint32_t>(n);
  return status::success();
}

/// Convenience overload with scratch on the stack (8 KiB).
template <class Backend = simd::best_backend>
inline status compute_histogram(const_gray8_view in, histogram256& h, int row_step = 1) noexcept {
  histogram_scratch scratch;
  return compute_histogram<Backend>(in, h, scratch, row_step);
}

}  // namespace quadnav::image
