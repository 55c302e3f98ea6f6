/// @file
/// The stereo front end of the VO pipeline: per raw (distorted) stereo pair, enhance and extract
/// ORB features in both images (features/orb.hpp, the enhancement a policy), rectify the
/// keypoint positions through the calibration (camera/rectify.hpp: unproject with the distortion
/// model, rotate into the rectified frame, project with the shared pinhole), and match them
/// along rectified rows (detail/stereo_rows.hpp). The result feeds stereo_tracker::track.
///
/// Rectifying keypoints instead of images saves two full-image remaps per frame; ORB-SLAM
/// undistorts its keypoints the same way for monocular and RGB-D input. The images themselves are
/// not rectified, so a descriptor sees the slightly distorted patch (EuRoC's distortion is mild
/// at the patch scale).
///
/// `prepare(w, h)` allocates every buffer; process() on frames of that size never allocates.
#pragma once

#include <chrono>
#include <cstddef>
#include <vector>

#include <Eigen/Core>

#include "quadnav/camera/camera.hpp"
#include "quadnav/camera/rectify.hpp"
#include "quadnav/core/span.hpp"
#include "quadnav/core/status.hpp"
#include "quadnav/features/orb.hpp"
#include "quadnav/image/enhance.hpp"
#include "quadnav/image/view.hpp"
#include "quadnav/vo/detail/stereo_rows.hpp"
#include "quadnav/vo/types.hpp"

namespace quadnav::vo {

/// Milliseconds per stage of one frontend::process() call.
struct frontend_times {
  double extract_left = 0, extract_right = 0, enhance = 0, rectify = 0, stereo = 0, total = 0;
};

/// @tparam Enhancement image/enhance.hpp policy applied to both images before extraction.
template <class Enhancement = image::no_enhancement>
class stereo_frontend {
 public:
  using extractor_t = features::orb_extractor<Enhancement>;

  /// `calib`: the raw stereo calibration; `rect`: its rectification (camera::stereo_rectify).
  stereo_frontend(const camera::stereo_calibration& calib, const camera::stereo_rectification& rect,
                  const features::orb_params& orb = {}, const detail::stereo_row_params& rows = {})
      : calib_(calib), rect_(rect), left_(orb), right_(orb), matcher_(rows) {
    cam_.f = rect.f;
    cam_.cx = rect.cx;
    cam_.cy = rect.cy;
    cam_.baseline = rect.baseline;
    cam_.width = rect.width;
    cam_.height = rect.height;
    cam_.scale_factor = static_cast<double>(orb.scale_factor);
  }

  /// The rectified stereo camera the tracker needs.
  const stereo_camera& camera() const noexcept { return cam_; }
  const frontend_times& last_times() const noexcept { return times_; }
  extractor_t& left_extractor() noexcept { return left_; }
  extractor_t& right_extractor() noexcept { return right_; }

  /// Allocates for w x h frames. Allocates.
  status prepare(int width, int height) {
    QUADNAV_TRY(cam_.validate());
    QUADNAV_TRY(left_.prepare(width, height));
    QUADNAV_TRY(right_.prepare(width, height));
    const std::size_t n = left_.max_keypoints();
    kp_l_.assign(n, features::orb_keypoint{});
    kp_r_.assign(n, features::orb_keypoint{});
    ds_l_.assign(n, features::orb_descriptor{});
    ds_r_.assign(n, features::orb_descriptor{});
    feats_l_.assign(n, stereo_feature{});
    feats_r_.assign(n, stereo_feature{});
    matcher_.prepare(n);
    width_ = width;
    height_ = height;
    return status::success();
  }

  /// Extracts, rectifies and stereo-matches one raw pair (same size). Returns the left features
  /// (a view into the front end's buffer, valid until the next call). Errors from the images
  /// (bad views, a size change without prepare) leave the previous output intact.
  /// No allocation after prepare() for this size.
  expected<span<const stereo_feature>> process(const_gray8_view left, const_gray8_view right) noexcept {
    using clock = std::chrono::steady_clock;
    const auto t0 = clock::now();
    QUADNAV_TRY(left.validate());
    QUADNAV_TRY(right.validate());
    if (left.width() != right.width() || left.height() != right.height())
      return status(errc::bad_size, "stereo_frontend: the two images differ in size");
    if (left.width() != width_ || left.height() != height_)
      return status(errc::not_initialized, "stereo_frontend: call prepare() for this frame size");
    auto nl = left_.extract(left, span<features::orb_keypoint>(kp_l_.data(), kp_l_.size()),
                            span<features::orb_descriptor>(ds_l_.data(), ds_l_.size()));
    if (!nl) return nl.error();
    const auto t1 = clock::now();
    auto nr = right_.extract(right, span<features::orb_keypoint>(kp_r_.data(), kp_r_.size()),
                             span<features::orb_descriptor>(ds_r_.data(), ds_r_.size()));
    if (!nr) return nr.error();
    const auto t2 = clock::now();
    const std::size_t n_l = rectify(kp_l_, ds_l_, *nl, calib_.cam0, 0, feats_l_);
    const std::size_t n_r = rectify(kp_r_, ds_r_, *nr, calib_.cam1, 1, feats_r_);
    const auto t3 = clock::now();
    auto m = matcher_.match(span<stereo_feature>(feats_l_.data(), n_l),
                            span<const stereo_feature>(feats_r_.data(), n_r), cam_.scale_factor);
    if (!m) return m.error();
    const auto t4 = clock::now();
    times_.extract_left = ms(t0, t1);
    times_.extract_right = ms(t1, t2);
    times_.enhance = left_.last_times().enhance + right_.last_times().enhance;
    times_.rectify = ms(t2, t3);
    times_.stereo = ms(t3, t4);
    times_.total = ms(t0, t4);
    return span<const stereo_feature>(feats_l_.data(), n_l);
  }

 private:
  static double ms(std::chrono::steady_clock::time_point a,
                   std::chrono::steady_clock::time_point b) noexcept {
    return std::chrono::duration<double, std::milli>(b - a).count();
  }

  /// Rectified features of the keypoints that unproject and land inside the rectified image.
  std::size_t rectify(const std::vector<features::orb_keypoint>& kps,
                      const std::vector<features::orb_descriptor>& ds, std::size_t n,
                      const camera::camera_calibration& cal, int which,
                      std::vector<stereo_feature>& out) const noexcept {
    std::size_t k = 0;
    for (std::size_t i = 0; i < n; ++i) {
      Eigen::Vector2d r;
      const Eigen::Vector2d uv(static_cast<double>(kps[i].x), static_cast<double>(kps[i].y));
      if (!camera::rectify_point(rect_, cal, which, uv, r).ok()) continue;
      if (!(r.x() >= 0 && r.y() >= 0 && r.x() < rect_.width && r.y() < rect_.height)) continue;
      stereo_feature& f = out[k++];
      f.u = static_cast<float>(r.x());
      f.v = static_cast<float>(r.y());
      f.ur = -1.0f;
      f.octave = kps[i].octave;
      for (int b = 0; b < 32; ++b) f.desc[b] = ds[i].bytes[b];
    }
    return k;
  }

  camera::stereo_calibration calib_;
  camera::stereo_rectification rect_;
  stereo_camera cam_;
  extractor_t left_, right_;
  detail::stereo_row_matcher matcher_;
  std::vector<features::orb_keypoint> kp_l_, kp_r_;
  std::vector<features::orb_descriptor> ds_l_, ds_r_;
  std::vector<stereo_feature> feats_l_, feats_r_;
  int width_ = 0, height_ = 0;
  frontend_times times_{};
};

}  // namespace quadnav::vo
