/// @file
/// A tiling 8-bit texture with a full mip pyramid and trilinear sampling, for the renderer.
///
/// Level 0 is the source image; level k+1 is the 2x2 box mean of level k, rounded
/// ((a + b + c + d + 2) >> 2), down to 1x1. Sizes must be powers of two so that every level
/// tiles with the same period (a texture repeats across a wall). Sampling takes texture
/// coordinates in level-0 texels and a footprint (level-0 texels covered by one image pixel);
/// the level of detail is lod = log2(footprint) (the isotropic rule of the OpenGL 4.6
/// specification, sec. 8.14.1), and the two nearest levels are sampled bilinearly and blended
/// (trilinear filtering, Williams, "Pyramidal parametrics", SIGGRAPH 1983). Without the mip
/// step a far, high-frequency texture aliases into noise; the tests show the difference.
///
/// Construction allocates (once); sampling never allocates and is `noexcept`.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "quadnav/core/status.hpp"
#include "quadnav/image/view.hpp"

namespace quadnav::render {

/// An immutable mip-mapped texture (power-of-two sides, repeat wrapping).
class mip_texture {
 public:
  static constexpr int k_max_levels = 16;

  mip_texture() = default;

  /// Builds the pyramid of `src`. Errors: an invalid view (see image_view::validate), sides that
  /// are not powers of two or exceed 2^15. Allocates the pyramid (about 4/3 of the source).
  static expected<mip_texture> make(const_gray8_view src) {
    QUADNAV_TRY(src.validate());
    auto pow2 = [](int v) { return v > 0 && v <= (1 << 15) && (v & (v - 1)) == 0; };
    if (!pow2(src.width()) || !pow2(src.height())) {
      return status(errc::bad_size, "texture sides must be powers of two (at most 32768)");
    }
    mip_texture t;
    int w = src.width();
    int h = src.height();
    std::size_t total = 0;
    while (true) {
      level_info& L = t.levels_[t.num_levels_++];
      L.width = w;
      L.height = h;
      L.offset = total;
      L.scale_u = static_cast<double>(w) / static_cast<double>(src.width());
      L.scale_v = static_cast<double>(h) / static_cast<double>(src.height());
      total += static_cast<std::size_t>(w) * static_cast<std::size_t>(h);
      if ((w == 1 && h == 1) || t.num_levels_ == k_max_levels) break;
      w = w > 1 ? w / 2 : 1;
      h = h > 1 ? h / 2 : 1;
    }
    t.texels_.resize(total);
    for (int y = 0; y < src.height(); ++y) {
      const std::uint8_t* s = src.row(y);
      std::uint8_t* d =
          t.texels_.data() + static_cast<std::size_t>(y) * static_cast<std::size_t>(src.width());
      for (int x = 0; x < src.width(); ++x) d[x] = s[x];
    }
    for (int k = 1; k < t.num_levels_; ++k) {
      const level_info& P = t.levels_[k - 1];
      const level_info& L = t.levels_[k];
      const std::uint8_t* p = t.texels_.data() + P.offset;
      std::uint8_t* d = t.texels_.data() + L.offset;
      const int sx = P.width > 1 ? 2 : 1;
      const int sy = P.height > 1 ? 2 : 1;
      for (int y = 0; y < L.height; ++y) {
        for (int x = 0; x < L.width; ++x) {
          const int x0 = x * sx, y0 = y * sy;
          const int x1 = x0 + sx - 1, y1 = y0 + sy - 1;
          auto at = [&](int xx, int yy) {
            return static_cast<unsigned>(
                p[static_cast<std::size_t>(yy) * static_cast<std::size_t>(P.width) +
                  static_cast<std::size_t>(xx)]);
          };
          const unsigned sum = at(x0, y0) + at(x1, y0) + at(x0, y1) + at(x1, y1);
          d[static_cast<std::size_t>(y) * static_cast<std::size_t>(L.width) +
            static_cast<std::size_t>(x)] = static_cast<std::uint8_t>((sum + 2u) >> 2);
        }
      }
    }
    return t;
  }

  int width() const noexcept { return num_levels_ > 0 ? levels_[0].width : 0; }
  int height() const noexcept { return num_levels_ > 0 ? levels_[0].height : 0; }
  int levels() const noexcept { return num_levels_; }
  bool empty() const noexcept { return num_levels_ == 0; }

  /// A view of level `k` (0 <= k < levels()).
  const_gray8_view level(int k) const noexcept {
    QUADNAV_ASSERT(k >= 0 && k < num_levels_, "mip level out of range");
    const level_info& L = levels_[k];
    return const_gray8_view(texels_.data() + L.offset, L.width, L.height);
  }

  /// Bilinear sample of level `k` at level-0 texel coordinates (u, v) (texel centres at
  /// integer + 0.5), wrapping in both directions. Returns a value in [0, 255].
  float bilinear(int k, double u, double v) const noexcept {
    QUADNAV_ASSERT(k >= 0 && k < num_levels_, "mip level out of range");
    const level_info& L = levels_[static_cast<unsigned>(k) & (k_max_levels - 1)];
    const double uk = u * L.scale_u - 0.5;
    const double vk = v * L.scale_v - 0.5;
    const double fu = std::floor(uk);
    const double fv = std::floor(vk);
    const float au = static_cast<float>(uk - fu);
    const float av = static_cast<float>(vk - fv);
    // wrap: sides are powers of two, so masking a two's-complement integer is a modulo
    const long long iu = static_cast<long long>(fu);
    const long long iv = static_cast<long long>(fv);
    const long long mw = L.width - 1;
    const long long mh = L.height - 1;
    const std::size_t x0 = static_cast<std::size_t>(iu & mw);
    const std::size_t x1 = static_cast<std::size_t>((iu + 1) & mw);
    const std::size_t y0 = static_cast<std::size_t>(iv & mh);
    const std::size_t y1 = static_cast<std::size_t>((iv + 1) & mh);
    const std::uint8_t* p = texels_.data() + L.offset;
    const std::size_t W = static_cast<std::size_t>(L.width);
    const float a = p[y0 * W + x0], b = p[y0 * W + x1];
    const float c = p[y1 * W + x0], d = p[y1 * W + x1];
    const float top = a + au * (b - a);
    const float bot = c + au * (d - c);
    return top + av * (bot - top);
  }

  /// Trilinear sample at level-0 texel coordinates (u, v) for a pixel footprint of `footprint`
  /// level-0 texels (lod = log2(footprint), clamped to the pyramid). `footprint` <= 1 samples
  /// level 0 bilinearly (magnification). Returns a value in [0, 255].
  float sample(double u, double v, double footprint) const noexcept {
    if (!(footprint > 1.0)) return bilinear(0, u, v);
    const double lod = std::log2(footprint);
    const double top = static_cast<double>(num_levels_ - 1);
    if (lod >= top) return bilinear(num_levels_ - 1, u, v);
    int k = static_cast<int>(lod);
    if (k > num_levels_ - 2) k = num_levels_ - 2;
    const float f = static_cast<float>(lod - static_cast<double>(k));
    const float s0 = bilinear(k, u, v);
    const float s1 = bilinear(k + 1, u, v);
    return s0 + f * (s1 - s0);
  }

 private:
  struct level_info {
    int width = 0, height = 0;
    double scale_u = 1.0, scale_v = 1.0;  ///< level texels per level-0 texel
    std::size_t offset = 0;
  };
  level_info levels_[k_max_levels] = {};
  int num_levels_ = 0;
  std::vector<std::uint8_t> texels_;
};

}  // namespace quadnav::render
