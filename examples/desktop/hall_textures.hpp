/// @file
/// The photographs of the rendered patrol hall (tests/data/render), loaded as gray mip textures:
/// shared by `quadnav render`, `quadnav track --images` and `quadnav experiment --images` so that
/// every one of them draws the same hall for the same seed.
#pragma once

#include <string>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "quadnav/image/opencv.hpp"
#include "quadnav/render/scene.hpp"
#include "quadnav/render/texture.hpp"

namespace quadnav_cli {

/// The wall photographs, in the order `render::build_patrol_hall` receives them.
inline constexpr const char* k_hall_wall_photos[] = {"building", "home",    "graf1", "box_in_scene",
                                                     "fruits",   "leuvenA", "stuff"};

/// Reads DIR/NAME.png as 8-bit gray, rounds its sides down to powers of two (at most 1024, area
/// resampling) for the tiling mip pyramid and adds it to `s`; `index` receives its id. On failure
/// `err` says which file and why.
inline bool load_texture_png(const std::string& dir, const std::string& name,
                             quadnav::render::scene& s, int& index, std::string& err) {
  cv::Mat m = cv::imread(dir + "/" + name + ".png", cv::IMREAD_GRAYSCALE);
  if (m.empty()) {
    err = "cannot read texture " + dir + "/" + name + ".png (--textures DIR)";
    return false;
  }
  auto pow2 = [](int v) {
    int p = 1;
    while (p * 2 <= v && p < 1024) p *= 2;
    return p;
  };
  if (pow2(m.cols) != m.cols || pow2(m.rows) != m.rows) {
    cv::Mat r;
    cv::resize(m, r, cv::Size(pow2(m.cols), pow2(m.rows)), 0, 0, cv::INTER_AREA);
    m = r;
  }
  auto t = quadnav::render::mip_texture::make(quadnav::view_of(m));
  if (!t) {
    err = "texture " + name + ": " + t.error().message();
    return false;
  }
  index = s.add_texture(std::move(t.value()));
  return true;
}

/// Loads the hall's wall, floor ("board") and ceiling ("aero1") photographs from `dir` into `s`
/// and records their ids in `d`.
inline bool load_hall_textures(const std::string& dir, quadnav::render::scene& s,
                               quadnav::render::dressing& d, std::string& err) {
  for (const char* name : k_hall_wall_photos) {
    int idx = 0;
    if (!load_texture_png(dir, name, s, idx, err)) return false;
    d.wall_textures.push_back(idx);
  }
  return load_texture_png(dir, "board", s, d.floor_texture, err) &&
         load_texture_png(dir, "aero1", s, d.ceiling_texture, err);
}

}  // namespace quadnav_cli
