// Shared set-up for the renderer tests: the shipped photo textures, procedural textures and
// small test scenes.
#pragma once

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <cstdint>
#include <string>

#include <Eigen/Geometry>

#include "quadnav/image/opencv.hpp"
#include "quadnav/render/scene.hpp"
#include "quadnav/render/texture.hpp"
#include "test_support.hpp"

namespace render_test {

using quadnav::render::mip_texture;

/// Names of the shipped photographs (tests/data/render, 256 x 256 gray, see PROVENANCE.md).
inline const char* const k_photos[] = {"building", "home",  "graf1", "box_in_scene", "fruits",
                                       "leuvenA",  "stuff", "board", "aero1"};

inline mip_texture load_photo(const std::string& name) {
  const cv::Mat m =
      cv::imread(quadnav_test::test_data("render/" + name + ".png"), cv::IMREAD_GRAYSCALE);
  REQUIRE_MESSAGE(!m.empty(), "missing fixture render/" << name << ".png");
  auto t = mip_texture::make(quadnav::view_of(m));
  REQUIRE(t.has_value());
  return std::move(t.value());
}

/// The patrol hall of `quadnav render` with the shipped photographs (walls, "board" floor,
/// "aero1" ceiling), dressed with seed 1; built once per test binary.
inline const quadnav::render::scene& patrol_hall() {
  static const quadnav::render::scene s = [] {
    quadnav::render::scene sc;
    quadnav::render::dressing d;
    for (int i = 0; i < 7; ++i) d.wall_textures.push_back(sc.add_texture(load_photo(k_photos[i])));
    d.floor_texture = sc.add_texture(load_photo("board"));
    d.ceiling_texture = sc.add_texture(load_photo("aero1"));
    REQUIRE(quadnav::render::build_patrol_hall(sc, d, quadnav::render::hall_params{}, 1).ok());
    return sc;
  }();
  return s;
}

inline mip_texture flat_texture(std::uint8_t value, int side = 16) {
  quadnav::gray8_image img(side, side);
  for (int y = 0; y < side; ++y)
    for (int x = 0; x < side; ++x) img(x, y) = value;
  auto t = mip_texture::make(img.cview());
  REQUIRE(t.has_value());
  return std::move(t.value());
}

/// A fronto-parallel rectangle of `w` x `h` metres centred on (cx, cy, z), u along +x, v
/// along +y (the camera frame at identity is world-aligned: x right, y down, z forward).
inline quadnav::render::textured_quad fronto_quad(double cx, double cy, double z, double w,
                                                  double h, int texture, double texel) {
  quadnav::render::textured_quad q;
  q.origin = Eigen::Vector3d(cx - 0.5 * w, cy - 0.5 * h, z);
  q.axis_u = Eigen::Vector3d::UnitX();
  q.axis_v = Eigen::Vector3d::UnitY();
  q.size_u = w;
  q.size_v = h;
  q.texture = texture;
  q.texel_size = texel;
  return q;
}

inline double mean_of(const quadnav::gray8_image& img) {
  double s = 0.0;
  for (int y = 0; y < img.height(); ++y)
    for (int x = 0; x < img.width(); ++x) s += img(x, y);
  return s / static_cast<double>(img.width() * img.height());
}

inline double std_of(const quadnav::gray8_image& img) {
  const double m = mean_of(img);
  double s = 0.0;
  for (int y = 0; y < img.height(); ++y)
    for (int x = 0; x < img.width(); ++x) s += (img(x, y) - m) * (img(x, y) - m);
  return std::sqrt(s / static_cast<double>(img.width() * img.height()));
}

}  // namespace render_test
