/// @file
/// A calibrated stereo pair riding on a moving body: auto-exposure, motion blur over the
/// exposure time, and the night sensor model (`image/sensor_model.hpp`) for dark stretches.
///
/// Exposure model. The scene's light level L in (0, 1] scales the irradiance of the lit scene
/// (L = 1 is the well-exposed render). The camera's auto-exposure lengthens the exposure time
/// to t_exp = clamp(t_day / L, t_day, t_max); the image then collects the fraction
/// e = L t_exp / t_day <= 1 of the lit exposure. A frame with e = 1 is the clean render; a frame
/// with e < 1 goes through the night sensor with exposure e (Poisson shot noise, Gaussian read
/// noise, 8-bit quantisation). Motion blur: the frame is the mean of `subframes` renders at the
/// body poses t_mid + t_exp ((i + 1/2) / N - 1/2), i = 0..N-1, so dark frames, with their long
/// exposures, blur more, as real ones do.
///
/// Seeds: each frame's sensor noise is seeded from (seed, frame index, camera), so a frame does
/// not depend on the order or number of frames rendered before it.
///
/// Construction allocates; `capture` never allocates.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "quadnav/camera/camera.hpp"
#include "quadnav/core/static_vector.hpp"
#include "quadnav/core/status.hpp"
#include "quadnav/image/sensor_model.hpp"
#include "quadnav/image/view.hpp"
#include "quadnav/render/renderer.hpp"
#include "quadnav/sim/random.hpp"

namespace quadnav::render {

/// The rotation from a forward-looking camera frame (x right, y down, z forward) to the body
/// frame (x forward, y left, z up).
inline Eigen::Matrix3d body_R_forward_camera() noexcept {
  Eigen::Matrix3d R;
  R << 0, 0, 1, -1, 0, 0, 0, -1, 0;
  return R;
}

/// An EuRoC-like stereo pair (MT9V034, 752 x 480, fx ~ 458 px, here without distortion) scaled
/// to `width` x `height`, with camera 0 on the left, a `baseline` (m) along the body's y axis,
/// mounted forward-looking at `mount` (m) in the body frame (the Go1's head). Rectified by
/// construction: equal intrinsics, parallel axes, cam1_T_cam0 = translation (-baseline, 0, 0).
inline camera::stereo_calibration go1_stereo_rig(int width = 752, int height = 480,
                                                 double baseline = 0.11,
                                                 const Eigen::Vector3d& mount = {0.28, 0.0, 0.06}) {
  camera::any_camera<double>::params_t p;
  p << 458.654 * static_cast<double>(width) / 752.0, 457.296 * static_cast<double>(height) / 480.0,
      0.5 * (width - 1), 0.5 * (height - 1), 0, 0, 0, 0;
  camera::stereo_calibration rig;
  for (int i = 0; i < 2; ++i) {
    camera::camera_calibration& c = i == 0 ? rig.cam0 : rig.cam1;
    c.name = i == 0 ? "cam0" : "cam1";
    c.model = camera::any_camera<double>(camera::model_kind::pinhole_radtan, p);
    c.width = width;
    c.height = height;
    c.rate_hz = 20.0;
    c.body_T_cam = Eigen::Isometry3d::Identity();
    c.body_T_cam.linear() = body_R_forward_camera();
    c.body_T_cam.translation() =
        mount + Eigen::Vector3d(0.0, i == 0 ? 0.5 * baseline : -0.5 * baseline, 0.0);
  }
  rig.cam1_T_cam0 = rig.cam1.body_T_cam.inverse() * rig.cam0.body_T_cam;
  return rig;
}

/// Exposure and sensor settings.
struct exposure_params {
  double day_exposure = 0.004;  ///< exposure time at light level 1 [s], > 0
  double max_exposure = 0.020;  ///< longest auto-exposure [s], >= day_exposure
  int subframes = 4;            ///< renders averaged per frame (1 = no motion blur), 1..32
  image::night_sensor_params
      sensor;  ///< shot/read noise and gammas (exposure and seed are set per frame)

  status validate() const noexcept {
    if (!(day_exposure > 0.0 && max_exposure >= day_exposure && max_exposure < 1.0))
      return status(errc::invalid_argument, "exposure times must satisfy 0 < day <= max < 1 s");
    if (subframes < 1 || subframes > static_cast<int>(renderer::k_max_subframes))
      return status(errc::invalid_argument, "subframes must be in [1, 32]");
    image::night_sensor_params s = sensor;
    s.exposure = 1.0;
    return s.validate();
  }
  /// The exposure time at light level `light` (auto-exposure).
  double exposure_time(double light) const noexcept {
    return std::clamp(day_exposure / light, day_exposure, max_exposure);
  }
  /// The fraction of the lit exposure a frame collects at `light`.
  double collected(double light) const noexcept {
    return std::min(1.0, light * exposure_time(light) / day_exposure);
  }
};

/// What one capture did.
struct capture_info {
  double exposure_time = 0.0;  ///< [s]
  double collected = 1.0;      ///< fraction of the lit exposure (1 = clean)
  bool night = false;          ///< true when the night sensor model ran
};

/// A stereo pair on a body; renders both cameras of one frame.
class stereo_camera {
 public:
  stereo_camera() = default;

  /// Prepares renderers for both cameras of `rig` over `sc`. `sc` must outlive this object.
  /// Errors: those of renderer::make and exposure_params::validate. Allocates.
  static expected<stereo_camera> make(const scene& sc, const camera::stereo_calibration& rig,
                                      const exposure_params& ex, std::uint64_t seed,
                                      const render_options& opt = {}) {
    QUADNAV_TRY(ex.validate());
    stereo_camera s;
    s.rig_ = rig;
    s.ex_ = ex;
    s.seed_ = seed;
    for (int i = 0; i < 2; ++i) {
      const camera::camera_calibration& c = i == 0 ? rig.cam0 : rig.cam1;
      expected<renderer> r = renderer::make(sc, c.model, c.width, c.height, opt);
      if (!r) return r.error();
      s.r_[i] = std::move(r.value());
    }
    return s;
  }

  const camera::stereo_calibration& rig() const noexcept { return rig_; }
  const exposure_params& exposure() const noexcept { return ex_; }
  renderer& camera_renderer(int i) noexcept { return r_[i == 0 ? 0 : 1]; }

  /// Renders frame `frame` (its index, for the noise seed) of camera `cam` (0 or 1) exposed
  /// around `t_mid` at light level `light` in (0, 1]. `world_T_body(double t)` returns the body
  /// pose (Eigen::Isometry3d) at time t. `out` must have the camera's size. Errors (nothing
  /// written): a light level outside (0, 1], a non-finite time, the renderer's errors.
  /// No allocation (the pose functor must not allocate either).
  template <class PoseFn>
  status capture(const PoseFn& world_T_body, double t_mid, double light, std::uint64_t frame,
                 int cam, gray8_view out, capture_info* info = nullptr) noexcept {
    if (!(light > 0.0 && light <= 1.0))
      return status(errc::invalid_argument, "light must be in (0, 1]");
    if (!std::isfinite(t_mid)) return status(errc::not_finite, "the frame time is not finite");
    if (cam != 0 && cam != 1) return status(errc::invalid_argument, "camera index must be 0 or 1");
    const camera::camera_calibration& c = cam == 0 ? rig_.cam0 : rig_.cam1;
    const double t_exp = ex_.exposure_time(light);
    const double e = ex_.collected(light);
    const int n = ex_.subframes;
    static_vector<Eigen::Isometry3d, renderer::k_max_subframes> poses;
    for (int i = 0; i < n; ++i) {
      const double f = n == 1 ? 0.0 : (static_cast<double>(i) + 0.5) / n - 0.5;
      const Eigen::Isometry3d wb = world_T_body(t_mid + f * t_exp);
      static_cast<void>(poses.push_back(wb * c.body_T_cam));
    }
    QUADNAV_TRY(r_[cam].render(span<const Eigen::Isometry3d>(poses.data(), poses.size()), out));
    const bool night = e < 1.0 - 1e-12;
    if (night) {
      image::night_sensor_params sp = ex_.sensor;
      sp.exposure = std::max(e, 1e-6);
      sp.seed = frame_seed(frame, cam);
      image::night_sensor sensor(sp);
      QUADNAV_TRY(sensor.render(out, out));
    }
    if (info != nullptr) *info = capture_info{t_exp, e, night};
    return status::success();
  }

  /// The sensor-noise seed of a frame and camera (a hash of the object's seed).
  std::uint32_t frame_seed(std::uint64_t frame, int cam) const noexcept {
    std::uint64_t st =
        seed_ ^ (0x9E3779B97F4A7C15ULL * (2 * frame + static_cast<std::uint64_t>(cam) + 1));
    return static_cast<std::uint32_t>(sim::splitmix64(st) >> 32);
  }

 private:
  camera::stereo_calibration rig_;
  exposure_params ex_;
  std::uint64_t seed_ = 1;
  renderer r_[2];
};

}  // namespace quadnav::render
