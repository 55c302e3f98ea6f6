/// @file
/// The stereo front end of the VO pipeline: per raw stereo pair, enhance and extract ORB features
/// in both images (features/orb.hpp, the enhancement a policy), stereo-match them along rectified
/// rows and hand rectified features to stereo_tracker::track.
///
/// Two stereo methods (`frontend_params::method`):
///  - `subpixel` (default): ORB-SLAM's stereo frame with patch-based sub-pixel disparity
///    (vo/stereo_match.hpp: row band, Hamming, zero-mean SSD parabola on the keypoint's pyramid
///    level, SAD outlier test). The patches must come from row-aligned images, so:
///      * when the rig is already row-aligned (no distortion, parallel cameras with rows that
///        agree; detected at construction: each camera's raw-to-rectified map is an axis-aligned
///        affine map within 0.02 px on a 5 x 5 grid and the two row maps agree within 0.25 px),
///        ORB runs on the raw images and the matched positions are mapped to the rectified frame
///        by those affine maps (exact for such rigs: rendered sequences, rectified data sets);
///      * otherwise both raw images are first remapped into the rectified geometry
///        (camera::make_rectify_table + image::remap, tables built by prepare()) and ORB runs
///        on the rectified images.
///  - `rows`: the older, cheaper path: ORB on the raw images, keypoint positions rectified
///    through the calibration (camera::rectify_point), matched along rows by descriptor only
///    (detail/stereo_rows.hpp; the right column keeps the keypoint's quantisation).
///
/// Enhancement runs inside the extractor, so the sub-pixel patches are compared on the enhanced
/// level images (this matters at night).
///
/// `prepare(w, h)` allocates every buffer (and the remap tables when needed); process() on frames
/// of that size never allocates.
#pragma once

#include <chrono>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "quadnav/camera/camera.hpp"
#include "quadnav/camera/rectify.hpp"
#include "quadnav/core/span.hpp"
#include "quadnav/core/status.hpp"
#include "quadnav/features/orb.hpp"
#include "quadnav/image/enhance.hpp"
#include "quadnav/image/remap.hpp"
#include "quadnav/image/view.hpp"
#include "quadnav/vo/detail/stereo_rows.hpp"
#include "quadnav/vo/stereo_match.hpp"
#include "quadnav/vo/types.hpp"

namespace quadnav::vo {

/// Milliseconds per stage of one frontend::process() call (`remap`: image rectification, only
/// on the sub-pixel path of a rig that is not row-aligned; `rectify`: keypoint positions).
struct frontend_times {
  double extract_left = 0, extract_right = 0, enhance = 0, remap = 0, rectify = 0, stereo = 0,
         total = 0;
};

/// How the front end matches the two images (see the file comment).
enum class stereo_method : std::uint8_t {
  subpixel,  ///< vo/stereo_match.hpp: ORB-SLAM's matcher with sub-pixel patch refinement
  rows,      ///< detail/stereo_rows.hpp on rectified keypoint positions, no refinement
};

constexpr const char* to_string(stereo_method m) noexcept {
  return m == stereo_method::subpixel ? "subpixel" : "rows";
}

/// Front-end settings.
struct frontend_params {
  features::orb_params orb{};
  stereo_method method = stereo_method::subpixel;
  stereo_match_params subpixel{};    ///< the sub-pixel matcher's settings
  detail::stereo_row_params rows{};  ///< the row matcher's settings
};

/// @tparam Enhancement image/enhance.hpp policy applied to both images before extraction.
template <class Enhancement = image::no_enhancement>
class stereo_frontend {
 public:
  using extractor_t = features::orb_extractor<Enhancement>;

  /// `calib`: the raw stereo calibration; `rect`: its rectification (camera::stereo_rectify).
  /// Decides whether the rig is row-aligned (no allocation beyond the copies of the inputs).
  stereo_frontend(const camera::stereo_calibration& calib, const camera::stereo_rectification& rect,
                  const frontend_params& p)
      : calib_(calib),
        rect_(rect),
        p_(p),
        left_(p.orb),
        right_(p.orb),
        rows_(p.rows),
        matcher_(0, p.subpixel) {
    cam_.f = rect.f;
    cam_.cx = rect.cx;
    cam_.cy = rect.cy;
    cam_.baseline = rect.baseline;
    cam_.width = rect.width;
    cam_.height = rect.height;
    cam_.scale_factor = static_cast<double>(p.orb.scale_factor);
    aligned_ =
        affine_map(calib_.cam0, 0, map_[0]) && affine_map(calib_.cam1, 1, map_[1]) && rows_agree();
  }

  /// The earlier signature: ORB settings and the sub-pixel method.
  stereo_frontend(const camera::stereo_calibration& calib, const camera::stereo_rectification& rect,
                  const features::orb_params& orb = {})
      : stereo_frontend(calib, rect, params_with(orb)) {}

  /// The rectified stereo camera the tracker needs.
  const stereo_camera& camera() const noexcept { return cam_; }
  const frontend_times& last_times() const noexcept { return times_; }
  extractor_t& left_extractor() noexcept { return left_; }
  extractor_t& right_extractor() noexcept { return right_; }
  stereo_method method() const noexcept { return p_.method; }
  /// True when the raw images are already row-aligned (no image remap on the sub-pixel path).
  bool row_aligned() const noexcept { return aligned_; }
  /// True when process() remaps the images (sub-pixel method on a rig that is not row-aligned).
  bool remaps_images() const noexcept { return p_.method == stereo_method::subpixel && !aligned_; }

  /// Allocates for w x h raw frames (and, when remaps_images(), builds the two rectification
  /// tables: set-up time, about half a second at 752 x 480). Allocates.
  status prepare(int width, int height) {
    QUADNAV_TRY(cam_.validate());
    if (remaps_images()) {
      if (width != calib_.cam0.width || height != calib_.cam0.height ||
          width != calib_.cam1.width || height != calib_.cam1.height)
        return status(errc::bad_size, "stereo_frontend: frame size differs from the calibration");
      auto t0 = camera::make_rectify_table(rect_, calib_.cam0, 0);
      if (!t0) return t0.error();
      auto t1 = camera::make_rectify_table(rect_, calib_.cam1, 1);
      if (!t1) return t1.error();
      table_[0] = std::move(*t0);
      table_[1] = std::move(*t1);
      rectified_[0] = gray8_image(rect_.width, rect_.height);
      rectified_[1] = gray8_image(rect_.width, rect_.height);
      QUADNAV_TRY(left_.prepare(rect_.width, rect_.height));
      QUADNAV_TRY(right_.prepare(rect_.width, rect_.height));
    } else {
      QUADNAV_TRY(left_.prepare(width, height));
      QUADNAV_TRY(right_.prepare(width, height));
    }
    const std::size_t n = left_.max_keypoints();
    kp_l_.assign(n, features::orb_keypoint{});
    kp_r_.assign(n, features::orb_keypoint{});
    ds_l_.assign(n, features::orb_descriptor{});
    ds_r_.assign(n, features::orb_descriptor{});
    feats_l_.assign(n, stereo_feature{});
    feats_r_.assign(n, stereo_feature{});
    rows_.prepare(n);
    matcher_ = stereo_matcher(n, p_.subpixel);
    matches_.assign(n, stereo_match{});
    width_ = width;
    height_ = height;
    return status::success();
  }

  /// Extracts, stereo-matches and rectifies one raw pair (same size). Returns the left features
  /// in rectified coordinates (a view into the front end's buffer, valid until the next call).
  /// Errors from the images (bad views, a size change without prepare) leave the previous
  /// output intact. No allocation after prepare() for this size.
  expected<span<const stereo_feature>> process(const_gray8_view left,
                                               const_gray8_view right) noexcept {
    using clock = std::chrono::steady_clock;
    const auto t0 = clock::now();
    QUADNAV_TRY(left.validate());
    QUADNAV_TRY(right.validate());
    if (left.width() != right.width() || left.height() != right.height())
      return status(errc::bad_size, "stereo_frontend: the two images differ in size");
    if (left.width() != width_ || left.height() != height_)
      return status(errc::not_initialized, "stereo_frontend: call prepare() for this frame size");
    const_gray8_view in_l = left, in_r = right;
    double remap_ms = 0;
    if (remaps_images()) {
      QUADNAV_TRY(image::remap(table_[0], left, rectified_[0].view()));
      QUADNAV_TRY(image::remap(table_[1], right, rectified_[1].view()));
      in_l = rectified_[0].cview();
      in_r = rectified_[1].cview();
      remap_ms = ms(t0, clock::now());
    }
    const auto ta = clock::now();
    auto nl = left_.extract(in_l, span<features::orb_keypoint>(kp_l_.data(), kp_l_.size()),
                            span<features::orb_descriptor>(ds_l_.data(), ds_l_.size()));
    if (!nl) return nl.error();
    const auto t1 = clock::now();
    auto nr = right_.extract(in_r, span<features::orb_keypoint>(kp_r_.data(), kp_r_.size()),
                             span<features::orb_descriptor>(ds_r_.data(), ds_r_.size()));
    if (!nr) return nr.error();
    const auto t2 = clock::now();
    std::size_t n_out = 0;
    double rect_ms = 0, stereo_ms = 0;
    if (p_.method == stereo_method::rows) {
      const std::size_t n_l = rectify(kp_l_, ds_l_, *nl, calib_.cam0, 0, feats_l_);
      const std::size_t n_r = rectify(kp_r_, ds_r_, *nr, calib_.cam1, 1, feats_r_);
      const auto t3 = clock::now();
      auto m = rows_.match(span<stereo_feature>(feats_l_.data(), n_l),
                           span<const stereo_feature>(feats_r_.data(), n_r), cam_.scale_factor);
      if (!m) return m.error();
      rect_ms = ms(t2, t3);
      stereo_ms = ms(t3, clock::now());
      n_out = n_l;
    } else {
      stereo_rig rig;
      if (aligned_) {  // matching in raw pixels: the rig of the raw cam0
        rig.f = static_cast<float>(calib_.cam0.model.params[0]);
        rig.cx = static_cast<float>(calib_.cam0.model.params[2]);
        rig.cy = static_cast<float>(calib_.cam0.model.params[3]);
      } else {
        rig.f = static_cast<float>(rect_.f);
        rig.cx = static_cast<float>(rect_.cx);
        rig.cy = static_cast<float>(rect_.cy);
      }
      rig.baseline = static_cast<float>(rect_.baseline);
      auto m = matcher_.match(rig, span<const features::orb_keypoint>(kp_l_.data(), *nl),
                              span<const features::orb_descriptor>(ds_l_.data(), *nl),
                              span<const features::orb_keypoint>(kp_r_.data(), *nr),
                              span<const features::orb_descriptor>(ds_r_.data(), *nr),
                              pyramid_ref::of(left_), pyramid_ref::of(right_),
                              span<stereo_match>(matches_.data(), *nl));
      if (!m) return m.error();
      const auto t3 = clock::now();
      n_out = to_features(*nl);
      stereo_ms = ms(t2, t3);
      rect_ms = ms(t3, clock::now());
    }
    times_.extract_left = ms(ta, t1);
    times_.extract_right = ms(t1, t2);
    times_.enhance = left_.last_times().enhance + right_.last_times().enhance;
    times_.remap = remap_ms;
    times_.rectify = rect_ms;
    times_.stereo = stereo_ms;
    times_.total = ms(t0, clock::now());
    return span<const stereo_feature>(feats_l_.data(), n_out);
  }

 private:
  /// raw -> rectified pixel map of one camera: u' = au u + bu, v' = av v + bv.
  struct axis_map {
    double au = 1, bu = 0, av = 1, bv = 0;
  };

  static frontend_params params_with(const features::orb_params& orb) noexcept {
    frontend_params p;
    p.orb = orb;
    return p;
  }

  static double ms(std::chrono::steady_clock::time_point a,
                   std::chrono::steady_clock::time_point b) noexcept {
    return std::chrono::duration<double, std::milli>(b - a).count();
  }

  /// True when rectify_point of camera `which` is an axis-aligned affine map (within 0.02 px on
  /// a 5 x 5 grid of the raw image), which it is for an undistorted camera whose rectifying
  /// rotation is the identity.
  bool affine_map(const camera::camera_calibration& cal, int which, axis_map& out) const noexcept {
    if (cal.width < 2 || cal.height < 2) return false;
    const double w = cal.width - 1, h = cal.height - 1;
    Eigen::Vector2d a, b;
    if (!camera::rectify_point(rect_, cal, which, Eigen::Vector2d(0, 0), a).ok() ||
        !camera::rectify_point(rect_, cal, which, Eigen::Vector2d(w, h), b).ok())
      return false;
    out.au = (b.x() - a.x()) / w;
    out.bu = a.x();
    out.av = (b.y() - a.y()) / h;
    out.bv = a.y();
    if (!(out.au > 0 && out.av > 0)) return false;
    for (int i = 0; i <= 4; ++i) {
      for (int j = 0; j <= 4; ++j) {
        const Eigen::Vector2d uv(w * i / 4.0, h * j / 4.0);
        Eigen::Vector2d r;
        if (!camera::rectify_point(rect_, cal, which, uv, r).ok()) return false;
        if (std::abs(r.x() - (out.au * uv.x() + out.bu)) > 0.02 ||
            std::abs(r.y() - (out.av * uv.y() + out.bv)) > 0.02)
          return false;
      }
    }
    return true;
  }

  /// The raw rows of the two cameras show the same rectified row (within 0.25 px): raw-image
  /// patches can then be compared along a raw row.
  bool rows_agree() const noexcept {
    for (double v : {0.0, static_cast<double>(calib_.cam0.height - 1)}) {
      const double r0 = map_[0].av * v + map_[0].bv, r1 = map_[1].av * v + map_[1].bv;
      if (!(std::abs(r0 - r1) <= 0.25)) return false;
    }
    return std::abs(map_[0].au / map_[1].au - 1.0) < 1e-3;
  }

  /// Rectified features from the sub-pixel matches (the affine maps on a row-aligned rig, the
  /// identity on rectified images). Keypoints whose position falls outside the rectified image
  /// are dropped; a right column mapped below 0 loses its depth.
  std::size_t to_features(std::size_t n) noexcept {
    std::size_t k = 0;
    for (std::size_t i = 0; i < n; ++i) {
      const features::orb_keypoint& kp = kp_l_[i];
      double u = static_cast<double>(kp.x), v = static_cast<double>(kp.y);
      double ur = matches_[i].valid() ? static_cast<double>(matches_[i].u_right) : -1.0;
      if (aligned_) {
        u = map_[0].au * u + map_[0].bu;
        v = map_[0].av * v + map_[0].bv;
        if (ur >= 0) ur = map_[1].au * ur + map_[1].bu;
      }
      if (!(u >= 0 && v >= 0 && u < rect_.width && v < rect_.height)) continue;
      stereo_feature& f = feats_l_[k++];
      f.u = static_cast<float>(u);
      f.v = static_cast<float>(v);
      f.ur = matches_[i].valid() && ur >= 0 && ur < u ? static_cast<float>(ur) : -1.0f;
      f.octave = kp.octave;
      for (int b = 0; b < 32; ++b) f.desc[b] = ds_l_[i].bytes[b];
    }
    return k;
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
  frontend_params p_;
  stereo_camera cam_;
  extractor_t left_, right_;
  detail::stereo_row_matcher rows_;
  stereo_matcher matcher_;
  axis_map map_[2];
  bool aligned_ = false;
  image::remap_table table_[2];
  gray8_image rectified_[2];
  std::vector<features::orb_keypoint> kp_l_, kp_r_;
  std::vector<features::orb_descriptor> ds_l_, ds_r_;
  std::vector<stereo_feature> feats_l_, feats_r_;
  std::vector<stereo_match> matches_;
  int width_ = 0, height_ = 0;
  frontend_times times_{};
};

}  // namespace quadnav::vo
