/// @file
/// The image pyramid of the ORB extractor: `levels` images, each `scale` times smaller than the
/// one before, made by a bilinear-downscale kernel policy from the level before (as ORB-SLAM2/3
/// build theirs).
///
/// Level l is `round(w / s_l)` x `round(h / s_l)` with `s_l = scale^l` accumulated in float and
/// `1 / s_l` in float (ORB-SLAM's sizes), so that keypoint coordinates agree with ORB-SLAM's.
/// Level images are owned, with rows padded to a multiple of 64 bytes plus 64 spare bytes that
/// SIMD kernels may read (never write).
#pragma once

#include <cmath>
#include <cstdint>
#include <cstring>
#include <vector>

#include "quadnav/core/status.hpp"
#include "quadnav/image/resize.hpp"
#include "quadnav/image/view.hpp"
#include "quadnav/simd/backend.hpp"

namespace quadnav::image {

/// Pyramid-kernel policy: the bilinear downscale of image/resize.hpp with backend `Backend`.
/// A kernel policy has `name` and `status run(bilinear_resizer&, const_gray8_view, gray8_view)`.
template <class Backend = simd::best_backend>
struct bilinear_kernel {
  using backend = Backend;
  static constexpr const char* name = "bilinear";
  status run(bilinear_resizer& r, const_gray8_view src, gray8_view dst) noexcept {
    return r.run<Backend>(src, dst);
  }
};

/// Owned pyramid levels plus the per-level resize tables.
template <class Kernel = bilinear_kernel<>>
class pyramid {
 public:
  static constexpr int max_levels = 32;

  /// Sizes, allocates and builds the tables for a `width` x `height` level 0. Allocates.
  /// Fails with bad_size when a level would be smaller than `min_size` pixels on a side.
  status prepare(int width, int height, int levels, float scale, int min_size = 8) {
    if (levels < 1 || levels > max_levels)
      return status(errc::invalid_argument, "pyramid levels must be in [1, 32]");
    if (!(scale > 1.0f && scale <= 1.75f))
      return status(errc::invalid_argument, "pyramid scale must be in (1, 1.75]");
    if (width <= 0 || height <= 0) return status(errc::empty_input, "the image is empty");
    int w[max_levels], h[max_levels];
    float s = 1.0f;
    for (int l = 0; l < levels; ++l) {
      if (l > 0) s *= scale;
      const float inv = 1.0f / s;
      w[l] = static_cast<int>(std::nearbyint(static_cast<float>(width) * inv));
      h[l] = static_cast<int>(std::nearbyint(static_cast<float>(height) * inv));
      if (w[l] < min_size || h[l] < min_size)
        return status(errc::bad_size, "the image is too small for the number of pyramid levels");
      scales_[l] = s;
    }
    levels_ = levels;
    for (int l = 0; l < levels; ++l) {
      const int stride = ((w[l] + 63) / 64) * 64 + 64;
      buffers_[l].assign(static_cast<std::size_t>(stride) * static_cast<std::size_t>(h[l] + 1), 0);
      views_[l] = gray8_view(buffers_[l].data(), w[l], h[l], stride);
      if (l > 0) QUADNAV_TRY(resizers_[l].prepare(w[l - 1], h[l - 1], w[l], h[l]));
    }
    return status::success();
  }

  int levels() const noexcept { return levels_; }
  /// `scale^l` as ORB-SLAM accumulates it (float).
  float scale(int l) const noexcept { return scales_[l]; }
  gray8_view level(int l) noexcept { return views_[l]; }
  const_gray8_view level(int l) const noexcept { return views_[l]; }

  /// Builds level `l` (1 <= l < levels()) from level l - 1, which must be built already. Lets a
  /// caller process each level right after making it, while it is in cache. Never allocates.
  status build_level(int l) noexcept {
    if (levels_ == 0) return status(errc::not_initialized, "pyramid::prepare was not called");
    if (l < 1 || l >= levels_) return status(errc::invalid_argument, "pyramid level out of range");
    return kernel_.run(resizers_[l], views_[l - 1], views_[l]);
  }

  /// Builds levels 1.. from level 0 (which the caller has written). Never allocates.
  status build() noexcept {
    if (levels_ == 0) return status(errc::not_initialized, "pyramid::prepare was not called");
    for (int l = 1; l < levels_; ++l)
      QUADNAV_TRY(kernel_.run(resizers_[l], views_[l - 1], views_[l]));
    return status::success();
  }

 private:
  int levels_ = 0;
  float scales_[max_levels] = {};
  std::vector<std::uint8_t> buffers_[max_levels];
  gray8_view views_[max_levels];
  bilinear_resizer resizers_[max_levels];
  Kernel kernel_{};
};

}  // namespace quadnav::image
