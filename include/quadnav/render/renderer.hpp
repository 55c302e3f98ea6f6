/// @file
/// Ray-casting renderer of textured planar scenes for a calibrated camera, with motion blur
/// over the exposure time.
///
/// Per pixel (integer pixel coordinates are pixel centres, the Kalibr/OpenCV convention): the
/// camera model's unprojection gives the ray r = (x_n, y_n, 1) in the camera frame (computed
/// once, at construction, so any distortion of `camera::any_camera` is honoured). A quad with
/// camera-frame normal n and offset d (n.X = d) is hit at depth Z = d / (n.r) (r has z = 1, so
/// the ray parameter is the depth). The nearest hit inside the rectangle wins; its texture
/// coordinate comes from the hit's coordinates along the quad's axes. The texture footprint of
/// the pixel is the derivative of the hit point with respect to the pixel,
///     dX/dx = Z (I - r n^T / (n.r)) dr/dx,   dr/dx = (1/fx, 0, 0),  dr/dy = (0, 1/fy, 0)
/// projected on the quad's axes and divided by the texel size; the mip level is log2 of the
/// larger of the two (see texture.hpp). Quads are culled per sub-frame by the bounding box of
/// their near-clipped projection in normalised coordinates (exact for the undistorted rays).
///
/// Motion blur: `render` averages the renders of N camera poses (sub-frames spread over the
/// exposure) before rounding to 8 bits. Everything is deterministic; there is no random input.
///
/// Construction allocates (ray table, accumulation buffer, per-quad scratch); `render` never
/// allocates.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "quadnav/camera/camera.hpp"
#include "quadnav/core/span.hpp"
#include "quadnav/core/status.hpp"
#include "quadnav/image/view.hpp"
#include "quadnav/render/scene.hpp"

namespace quadnav::render {

/// Renderer options.
struct render_options {
  bool mip_mapping = true;    ///< false samples level 0 only (aliases; for tests and benches)
  double near_clip = 0.02;    ///< rays hit nothing closer than this depth [m]
  float background = 0.0f;    ///< value of pixels whose ray hits no quad
  double pixel_step_x = 0.0;  ///< dr/dx for the footprint; 0 = 1 / fx of the model
  double pixel_step_y = 0.0;  ///< dr/dy; 0 = 1 / fy
};

/// Renders one camera's view of a scene. The scene must outlive the renderer and not change.
class renderer {
 public:
  /// The most sub-frames one render averages.
  static constexpr std::size_t k_max_subframes = 32;

  renderer() = default;

  /// Prepares rendering `sc` through `cam` at `width` x `height`. Errors: an invalid scene or
  /// camera, sizes outside [2, 8192], bad options. Allocates the ray table and buffers.
  static expected<renderer> make(const scene& sc, const camera::any_camera<double>& cam, int width,
                                 int height, const render_options& opt = {}) {
    QUADNAV_TRY(sc.validate());
    QUADNAV_TRY(cam.validate());
    if (width < 2 || height < 2 || width > 8192 || height > 8192) {
      return status(errc::bad_size, "render size must be in [2, 8192]");
    }
    if (!(opt.near_clip > 0.0) || !std::isfinite(opt.near_clip) ||
        !(opt.background >= 0.0f && opt.background <= 255.0f) || !(opt.pixel_step_x >= 0.0) ||
        !(opt.pixel_step_y >= 0.0)) {
      return status(errc::invalid_argument, "bad render options");
    }
    renderer r;
    r.scene_ = &sc;
    r.width_ = width;
    r.height_ = height;
    r.opt_ = opt;
    r.step_x_ = opt.pixel_step_x > 0.0 ? opt.pixel_step_x : 1.0 / cam.params[0];
    r.step_y_ = opt.pixel_step_y > 0.0 ? opt.pixel_step_y : 1.0 / cam.params[1];
    const std::size_t n = static_cast<std::size_t>(width) * static_cast<std::size_t>(height);
    r.rays_.assign(2 * n, 0.0);
    r.valid_.assign(n, 0);
    for (int y = 0; y < height; ++y) {
      for (int x = 0; x < width; ++x) {
        Eigen::Vector3d b;
        const std::size_t i = static_cast<std::size_t>(y) * static_cast<std::size_t>(width) +
                              static_cast<std::size_t>(x);
        if (cam.unproject(Eigen::Vector2d(x, y), b).ok() && b.z() > 1e-6) {
          r.rays_[2 * i] = b.x() / b.z();
          r.rays_[2 * i + 1] = b.y() / b.z();
          r.valid_[i] = 1;
        }
      }
    }
    r.accum_.assign(n, 0.0f);
    r.cam_quads_.resize(sc.quads.size());
    r.visible_.resize(sc.quads.size());
    return r;
  }

  int width() const noexcept { return width_; }
  int height() const noexcept { return height_; }

  /// Renders the mean of the views from the camera poses `world_T_cam` (1 to k_max_subframes
  /// sub-frames; camera frame x right, y down, z forward) into `out` (width() x height()).
  /// Errors (nothing written): an unprepared renderer, a bad or mis-sized view, no pose or too
  /// many, a non-finite pose. No allocation.
  status render(span<const Eigen::Isometry3d> world_T_cam, gray8_view out) noexcept {
    if (scene_ == nullptr) return status(errc::not_initialized, "the renderer is not prepared");
    QUADNAV_TRY(const_gray8_view(out).validate());
    if (out.width() != width_ || out.height() != height_) {
      return status(errc::bad_size, "the output view does not match the render size");
    }
    if (world_T_cam.empty() || world_T_cam.size() > k_max_subframes) {
      return status(errc::invalid_argument, "render needs 1 to 32 sub-frame poses");
    }
    for (const Eigen::Isometry3d& T : world_T_cam) {
      if (!T.matrix().allFinite()) return status(errc::not_finite, "a camera pose is not finite");
    }
    std::fill(accum_.begin(), accum_.end(), 0.0f);
    for (const Eigen::Isometry3d& T : world_T_cam) accumulate(T);
    const float inv = 1.0f / static_cast<float>(world_T_cam.size());
    for (int y = 0; y < height_; ++y) {
      std::uint8_t* row = out.row(y);
      const float* a =
          accum_.data() + static_cast<std::size_t>(y) * static_cast<std::size_t>(width_);
      for (int x = 0; x < width_; ++x) {
        float v = a[x] * inv;
        v = v < 0.0f ? 0.0f : (v > 255.0f ? 255.0f : v);
        row[x] = static_cast<std::uint8_t>(static_cast<int>(v + 0.5f));
      }
    }
    return status::success();
  }

  /// Depth (camera z, m) of the nearest surface along pixel (x, y)'s ray from `world_T_cam`, or
  /// +infinity when the ray hits nothing. No allocation (for tests and ground truth).
  double depth_at(const Eigen::Isometry3d& world_T_cam, int x, int y) noexcept {
    if (scene_ == nullptr || x < 0 || y < 0 || x >= width_ || y >= height_) {
      return std::numeric_limits<double>::infinity();
    }
    prepare(world_T_cam);
    const std::size_t i = static_cast<std::size_t>(y) * static_cast<std::size_t>(width_) +
                          static_cast<std::size_t>(x);
    if (!valid_[i]) return std::numeric_limits<double>::infinity();
    int best = -1;
    double a = 0.0, b = 0.0;
    const double z = nearest(rays_[2 * i], rays_[2 * i + 1], best, a, b);
    return best < 0 ? std::numeric_limits<double>::infinity() : z;
  }

 private:
  struct cam_quad {
    double nx, ny, nz, d;   // plane n.X = d in the camera frame
    double ux, uy, uz, ou;  // a = Z (u.r) - ou
    double vx, vy, vz, ov;  // b = Z (v.r) - ov
    double size_u, size_v;
    double xmin, xmax, ymin, ymax;  // bounding box in normalised coordinates
    bool visible;
  };

  void prepare(const Eigen::Isometry3d& world_T_cam) noexcept {
    const Eigen::Matrix3d Rt = world_T_cam.rotation().transpose();
    const Eigen::Vector3d c = world_T_cam.translation();
    num_visible_ = 0;
    for (std::size_t k = 0; k < scene_->quads.size(); ++k) {
      const textured_quad& q = scene_->quads[k];
      cam_quad& cq = cam_quads_[k];
      const Eigen::Vector3d o = Rt * (q.origin - c);
      const Eigen::Vector3d u = Rt * q.axis_u;
      const Eigen::Vector3d v = Rt * q.axis_v;
      const Eigen::Vector3d n = u.cross(v);
      cq.nx = n.x();
      cq.ny = n.y();
      cq.nz = n.z();
      cq.d = n.dot(o);
      cq.ux = u.x();
      cq.uy = u.y();
      cq.uz = u.z();
      cq.ou = u.dot(o);
      cq.vx = v.x();
      cq.vy = v.y();
      cq.vz = v.z();
      cq.ov = v.dot(o);
      cq.size_u = q.size_u;
      cq.size_v = q.size_v;
      // clip the rectangle to z >= near and bound its projection
      const Eigen::Vector3d corners[4] = {o, o + q.size_u * u, o + q.size_u * u + q.size_v * v,
                                          o + q.size_v * v};
      const double zn = opt_.near_clip;
      double xmin = std::numeric_limits<double>::infinity(), xmax = -xmin;
      double ymin = xmin, ymax = -xmin;
      int kept = 0;
      auto add = [&](const Eigen::Vector3d& p) {
        const double px = p.x() / p.z(), py = p.y() / p.z();
        xmin = std::min(xmin, px);
        xmax = std::max(xmax, px);
        ymin = std::min(ymin, py);
        ymax = std::max(ymax, py);
        ++kept;
      };
      for (int e = 0; e < 4; ++e) {
        const Eigen::Vector3d& p0 = corners[e];
        const Eigen::Vector3d& p1 = corners[(e + 1) % 4];
        const bool in0 = p0.z() >= zn, in1 = p1.z() >= zn;
        if (in0) add(p0);
        if (in0 != in1) {
          const double f = (zn - p0.z()) / (p1.z() - p0.z());
          Eigen::Vector3d p = p0 + f * (p1 - p0);
          p.z() = zn;
          add(p);
        }
      }
      cq.visible = kept > 0 && std::abs(cq.d) > 1e-12;
      // a small margin keeps pixels on the projected edge inside the box
      const double m = 1e-9 + 1e-9 * std::max(std::abs(xmax), std::abs(ymax));
      cq.xmin = xmin - m;
      cq.xmax = xmax + m;
      cq.ymin = ymin - m;
      cq.ymax = ymax + m;
      if (cq.visible) visible_[num_visible_++] = k;
    }
  }

  /// Nearest hit along r = (rx, ry, 1): returns the depth and sets the quad index and (a, b).
  double nearest(double rx, double ry, int& best, double& best_a, double& best_b) const noexcept {
    double best_z = std::numeric_limits<double>::infinity();
    best = -1;
    for (std::size_t j = 0; j < num_visible_; ++j) {
      const std::size_t k = visible_[j];
      const cam_quad& q = cam_quads_[k];
      if (rx < q.xmin || rx > q.xmax || ry < q.ymin || ry > q.ymax) continue;
      const double den = q.nx * rx + q.ny * ry + q.nz;
      if (den == 0.0) continue;
      const double z = q.d / den;
      if (!(z >= opt_.near_clip) || !(z < best_z)) continue;
      const double a = z * (q.ux * rx + q.uy * ry + q.uz) - q.ou;
      if (a < 0.0 || a > q.size_u) continue;
      const double b = z * (q.vx * rx + q.vy * ry + q.vz) - q.ov;
      if (b < 0.0 || b > q.size_v) continue;
      best_z = z;
      best = static_cast<int>(k);
      best_a = a;
      best_b = b;
    }
    return best_z;
  }

  void accumulate(const Eigen::Isometry3d& world_T_cam) noexcept {
    prepare(world_T_cam);
    for (int y = 0; y < height_; ++y) {
      float* acc = accum_.data() + static_cast<std::size_t>(y) * static_cast<std::size_t>(width_);
      for (int x = 0; x < width_; ++x) {
        const std::size_t i = static_cast<std::size_t>(y) * static_cast<std::size_t>(width_) +
                              static_cast<std::size_t>(x);
        if (!valid_[i]) {
          acc[x] += opt_.background;
          continue;
        }
        const double rx = rays_[2 * i], ry = rays_[2 * i + 1];
        int k = -1;
        double a = 0.0, b = 0.0;
        const double z = nearest(rx, ry, k, a, b);
        if (k < 0) {
          acc[x] += opt_.background;
          continue;
        }
        const textured_quad& q = scene_->quads[static_cast<std::size_t>(k)];
        const cam_quad& cq = cam_quads_[static_cast<std::size_t>(k)];
        double footprint = 0.0;
        if (opt_.mip_mapping) {
          // dX/dx = Z (dr - r (n.dr)/(n.r)); project on u and v (metres), then texels
          const double den = cq.nx * rx + cq.ny * ry + cq.nz;
          const double kx = cq.nx * step_x_ / den, ky = cq.ny * step_y_ / den;
          // dX/dx = Z * (step_x e_x - r * kx), dX/dy = Z * (step_y e_y - r * ky)
          const double ur = cq.ux * rx + cq.uy * ry + cq.uz;
          const double vr = cq.vx * rx + cq.vy * ry + cq.vz;
          const double dax = z * (cq.ux * step_x_ - ur * kx);
          const double dbx = z * (cq.vx * step_x_ - vr * kx);
          const double day = z * (cq.uy * step_y_ - ur * ky);
          const double dby = z * (cq.vy * step_y_ - vr * ky);
          const double fx2 = dax * dax + dbx * dbx;
          const double fy2 = day * day + dby * dby;
          footprint = std::sqrt(std::max(fx2, fy2)) / q.texel_size;
        }
        const mip_texture& t = scene_->textures[static_cast<std::size_t>(q.texture)];
        const double inv_texel = 1.0 / q.texel_size;
        const float s =
            t.sample((a + q.offset_u) * inv_texel, (b + q.offset_v) * inv_texel, footprint);
        acc[x] += q.albedo * s;
      }
    }
  }

  const scene* scene_ = nullptr;
  int width_ = 0, height_ = 0;
  render_options opt_;
  double step_x_ = 1.0, step_y_ = 1.0;
  std::vector<double> rays_;          // (x_n, y_n) per pixel
  std::vector<std::uint8_t> valid_;   // 1 when the pixel has a forward ray
  std::vector<float> accum_;          // sub-frame sum per pixel
  std::vector<cam_quad> cam_quads_;   // per-quad camera-frame data of the current sub-frame
  std::vector<std::size_t> visible_;  // indices of the quads not culled
  std::size_t num_visible_ = 0;
};

}  // namespace quadnav::render
