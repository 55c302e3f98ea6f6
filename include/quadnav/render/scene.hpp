/// @file
/// Textured planar scenes for the renderer: rectangles ("quads") in a z-up world frame, each
/// with a mip-mapped texture, a texel size in metres, a texture offset and an albedo; builders
/// for the patrol hall (a ring corridor around the 3 x 3 m square with a room and a few steps on
/// one side), a box room and a flight of steps; and the per-route-segment light schedule that
/// makes dark stretches.
///
/// A quad is the set origin + a axis_u + b axis_v, 0 <= a <= size_u, 0 <= b <= size_v, seen from
/// both sides. Its texture coordinate is (a + offset_u, b + offset_v) / texel_size (level-0
/// texels, repeating); axis_v usually points down a wall so that photographs stand upright.
///
/// Building a scene allocates; a built scene is read-only for the renderer.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "quadnav/core/status.hpp"
#include "quadnav/render/texture.hpp"
#include "quadnav/sim/random.hpp"

namespace quadnav::render {

/// One textured rectangle.
struct textured_quad {
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();   ///< corner at (a, b) = (0, 0), world [m]
  Eigen::Vector3d axis_u = Eigen::Vector3d::UnitX();  ///< unit edge direction of a
  Eigen::Vector3d axis_v = Eigen::Vector3d::UnitY();  ///< unit edge direction of b, orthogonal to u
  double size_u = 1.0;                                ///< edge lengths [m], > 0
  double size_v = 1.0;
  int texture = 0;            ///< index into scene::textures
  double texel_size = 0.004;  ///< metres per level-0 texel, > 0
  double offset_u = 0.0;      ///< texture offset [m]
  double offset_v = 0.0;
  float albedo = 1.0f;  ///< multiplies the texture value, in [0, 4]

  /// The world point at (a, b).
  Eigen::Vector3d point(double a, double b) const { return origin + a * axis_u + b * axis_v; }
};

/// A set of textured quads and their textures.
struct scene {
  std::vector<mip_texture> textures;
  std::vector<textured_quad> quads;

  /// Adds a texture and returns its index.
  int add_texture(mip_texture t) {
    textures.push_back(std::move(t));
    return static_cast<int>(textures.size()) - 1;
  }

  /// Checks every quad: finite geometry, unit orthogonal axes, positive sizes and texel size,
  /// a texture index in range, a finite albedo in [0, 4].
  status validate() const noexcept {
    if (quads.empty()) return status(errc::empty_input, "the scene has no quads");
    for (const textured_quad& q : quads) {
      if (!q.origin.allFinite() || !q.axis_u.allFinite() || !q.axis_v.allFinite() ||
          !std::isfinite(q.size_u) || !std::isfinite(q.size_v) || !std::isfinite(q.texel_size) ||
          !std::isfinite(q.offset_u) || !std::isfinite(q.offset_v) || !std::isfinite(q.albedo)) {
        return status(errc::not_finite, "a quad has a non-finite field");
      }
      if (std::abs(q.axis_u.norm() - 1.0) > 1e-9 || std::abs(q.axis_v.norm() - 1.0) > 1e-9 ||
          std::abs(q.axis_u.dot(q.axis_v)) > 1e-9) {
        return status(errc::invalid_argument, "quad axes must be orthogonal unit vectors");
      }
      if (!(q.size_u > 0.0 && q.size_v > 0.0 && q.texel_size > 0.0)) {
        return status(errc::invalid_argument, "quad sizes and texel sizes must be > 0");
      }
      if (q.texture < 0 || static_cast<std::size_t>(q.texture) >= textures.size() ||
          textures[static_cast<std::size_t>(q.texture)].empty()) {
        return status(errc::invalid_argument, "a quad names a texture the scene does not hold");
      }
      if (!(q.albedo >= 0.0f && q.albedo <= 4.0f)) {
        return status(errc::invalid_argument, "quad albedo must be in [0, 4]");
      }
    }
    return status::success();
  }
};

/// How the builders dress surfaces: texture indices (into scene::textures) to draw from and
/// the texel size. Each wall panel picks a texture, an offset and an albedo from the seeded
/// random source, so one seed gives one scene.
struct dressing {
  std::vector<int> wall_textures;  ///< at least one
  int floor_texture = 0;
  int ceiling_texture = 0;
  double texel_size = 0.004;  ///< m per texel (256 texels = 1.02 m)
  double panel_width = 1.0;   ///< walls are split into panels about this wide [m]
  float albedo_min = 0.7f, albedo_max = 1.1f;
};

namespace detail {

inline float draw_albedo(sim::rng& r, const dressing& d) {
  return d.albedo_min + static_cast<float>(r.uniform()) * (d.albedo_max - d.albedo_min);
}

inline int draw_wall_texture(sim::rng& r, const dressing& d) {
  const std::size_t n = d.wall_textures.size();
  std::size_t i = static_cast<std::size_t>(r.uniform() * static_cast<double>(n));
  if (i >= n) i = n - 1;
  return d.wall_textures[i];
}

}  // namespace detail

/// Adds a vertical wall from (x0, y0) to (x1, y1) between heights z0 < z1, split into panels.
/// Textures stand upright (v down). Allocates.
inline void add_wall(scene& s, const dressing& d, sim::rng& r, double x0, double y0, double x1,
                     double y1, double z0, double z1) {
  const Eigen::Vector3d a(x0, y0, z1);
  const Eigen::Vector3d b(x1, y1, z1);
  const double length = (b - a).norm();
  if (!(length > 0.0) || !(z1 > z0) || d.wall_textures.empty()) return;
  const Eigen::Vector3d u = (b - a) / length;
  int panels = static_cast<int>(std::round(length / d.panel_width));
  if (panels < 1) panels = 1;
  const double w = length / panels;
  for (int i = 0; i < panels; ++i) {
    textured_quad q;
    q.origin = a + (w * i) * u;
    q.axis_u = u;
    q.axis_v = -Eigen::Vector3d::UnitZ();
    q.size_u = w;
    q.size_v = z1 - z0;
    q.texture = detail::draw_wall_texture(r, d);
    q.texel_size = d.texel_size;
    q.offset_u = r.uniform() * 256.0 * d.texel_size;
    q.offset_v = r.uniform() * 256.0 * d.texel_size;
    q.albedo = detail::draw_albedo(r, d);
    s.quads.push_back(q);
  }
}

/// Adds a horizontal rectangle [x0, x1] x [y0, y1] at height z. Allocates.
inline void add_horizontal(scene& s, int texture, double texel_size, sim::rng& r, double x0,
                           double y0, double x1, double y1, double z, float albedo) {
  textured_quad q;
  q.origin = Eigen::Vector3d(x0, y0, z);
  q.axis_u = Eigen::Vector3d::UnitX();
  q.axis_v = Eigen::Vector3d::UnitY();
  q.size_u = x1 - x0;
  q.size_v = y1 - y0;
  q.texture = texture;
  q.texel_size = texel_size;
  q.offset_u = r.uniform() * 64.0 * texel_size;
  q.offset_v = r.uniform() * 64.0 * texel_size;
  q.albedo = albedo;
  if (q.size_u > 0.0 && q.size_v > 0.0) s.quads.push_back(q);
}

/// Adds a flight of `count` steps of `rise` x `run` (m) and `width` (m), starting at floor level
/// at (x, y) and climbing along the horizontal unit direction (dx, dy); each step is a riser
/// (vertical, facing back down the flight) and a tread. Allocates.
inline void add_steps(scene& s, const dressing& d, sim::rng& r, double x, double y, double dx,
                      double dy, int count, double rise, double run, double width) {
  const double n = std::hypot(dx, dy);
  if (!(n > 0.0) || count < 1 || d.wall_textures.empty()) return;
  const Eigen::Vector3d fwd(dx / n, dy / n, 0.0);
  const Eigen::Vector3d side(-fwd.y(), fwd.x(), 0.0);  // left of the climbing direction
  const Eigen::Vector3d start(x, y, 0.0);
  for (int i = 0; i < count; ++i) {
    const Eigen::Vector3d base = start + (run * i) * fwd - 0.5 * width * side;
    textured_quad riser;
    riser.origin = base + Eigen::Vector3d(0.0, 0.0, rise * (i + 1));
    riser.axis_u = side;
    riser.axis_v = -Eigen::Vector3d::UnitZ();
    riser.size_u = width;
    riser.size_v = rise;
    riser.texture = detail::draw_wall_texture(r, d);
    riser.texel_size = d.texel_size;
    riser.offset_u = r.uniform() * 256.0 * d.texel_size;
    riser.offset_v = r.uniform() * 256.0 * d.texel_size;
    riser.albedo = detail::draw_albedo(r, d);
    s.quads.push_back(riser);
    textured_quad tread;
    tread.origin = base + Eigen::Vector3d(0.0, 0.0, rise * (i + 1));
    tread.axis_u = side;
    tread.axis_v = fwd;
    tread.size_u = width;
    tread.size_v = run;
    tread.texture = d.floor_texture;
    tread.texel_size = d.texel_size;
    tread.offset_u = r.uniform() * 256.0 * d.texel_size;
    tread.offset_v = r.uniform() * 256.0 * d.texel_size;
    tread.albedo = 0.8f * detail::draw_albedo(r, d);
    s.quads.push_back(tread);
  }
  // the flight's two side faces are left open: the hall's walls close them in the default scene
}

/// Adds a closed box room [x0, x1] x [y0, y1] x [0, height] seen from inside. Allocates.
inline void add_box_room(scene& s, const dressing& d, sim::rng& r, double x0, double y0, double x1,
                         double y1, double height) {
  add_wall(s, d, r, x0, y0, x1, y0, 0.0, height);
  add_wall(s, d, r, x1, y0, x1, y1, 0.0, height);
  add_wall(s, d, r, x1, y1, x0, y1, 0.0, height);
  add_wall(s, d, r, x0, y1, x0, y0, 0.0, height);
  add_horizontal(s, d.floor_texture, d.texel_size, r, x0, y0, x1, y1, 0.0, 0.8f);
  add_horizontal(s, d.ceiling_texture, d.texel_size, r, x0, y0, x1, y1, height, 0.9f);
}

/// Geometry of the patrol hall around the square route [0, side]^2 (walked along its edges).
struct hall_params {
  double side = 3.0;        ///< the route's square [m]
  double half_width = 0.6;  ///< corridor half width around the route [m]
  double room_depth = 2.0;  ///< extra depth of the room beyond the far side (y = side) [m]
  double height = 2.4;      ///< ceiling height [m]
  int steps = 3;            ///< steps against the room's far wall (0: none)
  double step_rise = 0.15, step_run = 0.3, step_width = 1.6;
};

/// The default scene: a ring corridor of width 2 half_width around a central block, whose far
/// side (y = side) opens into a room `room_depth` deeper with a flight of steps against its far
/// wall, floor and ceiling over everything. Every ray from inside hits a surface. Allocates;
/// the seed picks the panels' textures, offsets and albedos.
inline status build_patrol_hall(scene& s, const dressing& d, const hall_params& p,
                                std::uint64_t seed) {
  if (d.wall_textures.empty()) return status(errc::invalid_argument, "no wall textures");
  for (int t : d.wall_textures)
    if (t < 0 || static_cast<std::size_t>(t) >= s.textures.size())
      return status(errc::invalid_argument, "a wall texture index is out of range");
  if (!(p.side > 2.0 * p.half_width && p.half_width > 0.1 && p.height > 0.5 && p.room_depth >= 0.0))
    return status(errc::invalid_argument, "hall dimensions are inconsistent");
  sim::rng r(seed, 11);
  const double h = p.half_width;
  const double x0 = -h, y0 = -h, x1 = p.side + h, y1 = p.side + h + p.room_depth;
  // outer walls (seen from inside)
  add_wall(s, d, r, x0, y0, x1, y0, 0.0, p.height);
  add_wall(s, d, r, x1, y0, x1, y1, 0.0, p.height);
  add_wall(s, d, r, x1, y1, x0, y1, 0.0, p.height);
  add_wall(s, d, r, x0, y1, x0, y0, 0.0, p.height);
  // central block [h, side - h]^2 (seen from outside)
  const double bx0 = h, by0 = h, bx1 = p.side - h, by1 = p.side - h;
  add_wall(s, d, r, bx0, by0, bx0, by1, 0.0, p.height);
  add_wall(s, d, r, bx0, by1, bx1, by1, 0.0, p.height);
  add_wall(s, d, r, bx1, by1, bx1, by0, 0.0, p.height);
  add_wall(s, d, r, bx1, by0, bx0, by0, 0.0, p.height);
  add_horizontal(s, d.floor_texture, d.texel_size, r, x0, y0, x1, y1, 0.0, 0.8f);
  add_horizontal(s, d.ceiling_texture, d.texel_size, r, x0, y0, x1, y1, p.height, 0.9f);
  if (p.steps > 0) {
    const double depth = p.steps * p.step_run;
    add_steps(s, d, r, 0.5 * p.side, y1 - depth, 0.0, 1.0, p.steps, p.step_rise, p.step_run,
              p.step_width);
  }
  return s.validate();
}

/// Light level along a route: one level per route segment in (0, 1] (1 = the lit source
/// exposure), blended linearly over `ramp` metres of progress after each segment start, so
/// the lights fade in and out rather than switching in one frame.
struct light_schedule {
  std::vector<double> segment_level;  ///< empty = everywhere 1
  double ramp = 0.5;                  ///< [m]

  /// The level `s_in_segment` metres into route segment `segment` (taken modulo the number of
  /// levels); the blend into segment 0 starts from the last level (a closed loop). Empty
  /// `segment_level`: 1. No allocation.
  double level(std::size_t segment, double s_in_segment) const noexcept {
    const std::size_t n = segment_level.size();
    if (n == 0) return 1.0;
    const std::size_t i = segment % n;
    const double cur = segment_level[i];
    const double prev = segment_level[(i + n - 1) % n];
    if (!(ramp > 0.0) || s_in_segment >= ramp) return cur;
    const double f = s_in_segment <= 0.0 ? 0.0 : s_in_segment / ramp;
    return prev + f * (cur - prev);
  }
};

}  // namespace quadnav::render
