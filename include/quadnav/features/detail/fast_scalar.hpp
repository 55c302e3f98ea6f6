/// @file
/// Scalar reference of the FAST-9 (16-pixel circle) score row; defines every backend's result.
#pragma once

#include <cstddef>
#include <cstdint>

namespace quadnav::features::detail {

/// The Bresenham circle of radius 3 in contiguous order: (dx, dy) for k = 0..15.
inline constexpr int fast_circle[16][2] = {{0, -3}, {1, -3}, {2, -2}, {3, -1}, {3, 0},  {3, 1},
                                           {2, 2},  {1, 3},  {0, 3},  {-1, 3}, {-2, 2}, {-3, 1},
                                           {-3, 0}, {-3, -1}, {-2, -2}, {-1, -3}};

/// Byte offsets of the circle for a row stride.
inline void fast_offsets(std::ptrdiff_t stride, std::ptrdiff_t off[16]) noexcept {
  for (int k = 0; k < 16; ++k) off[k] = fast_circle[k][1] * stride + fast_circle[k][0];
}

/// FAST-9 score of pixels c[begin..end): with d = the largest, over the 16 arcs of 9 contiguous
/// circle pixels and both polarities, of the smallest saturated difference to the centre, the
/// pixel is a corner for every threshold t < d (all 9 differ by more than t), so its score is
/// d - 1, the largest such t. `out[x]` is that score when it is >= `threshold`, else 0.
///
/// Early rejection. The output is nonzero exactly when d > threshold, that is when some arc of 9
/// has all its pixels q > v + threshold (or all q < v - threshold; v the centre). An arc of 9
/// contiguous positions holds two cardinal positions k and k + 4 (mod 16) of {0, 4, 8, 12}, so
/// the output is 0 unless, for some adjacent cardinal pair, both pixels are > v + threshold or
/// both are < v - threshold. Pixels that fail this test are written 0 without the 16-arc score;
/// the others get the full score, so the output is the same as scoring every pixel.
inline void fast9_row_scalar(const std::uint8_t* c, std::ptrdiff_t stride, int begin, int end,
                             int threshold, std::uint8_t* out) noexcept {
  std::ptrdiff_t off[16];
  fast_offsets(stride, off);
  for (int x = begin; x < end; ++x) {
    const std::uint8_t* p = c + x;
    const int v = p[0];
    {
      const int hi = v + threshold, lo = v - threshold;
      const int n = p[off[0]], e = p[off[4]], s = p[off[8]], w = p[off[12]];
      // Bit j: cardinal 4j is brighter (low nibble) or darker (high nibble) than the band.
      const unsigned m = static_cast<unsigned>(n > hi) | static_cast<unsigned>(e > hi) << 1 |
                         static_cast<unsigned>(s > hi) << 2 | static_cast<unsigned>(w > hi) << 3 |
                         static_cast<unsigned>(n < lo) << 4 | static_cast<unsigned>(e < lo) << 5 |
                         static_cast<unsigned>(s < lo) << 6 | static_cast<unsigned>(w < lo) << 7;
      // Each nibble rotated by one cardinal: bit j of `r` is cardinal j + 1 (mod 4).
      const unsigned r = ((m >> 1) & 0x77u) | ((m << 3) & 0x88u);
      if ((m & r) == 0) {
        out[x] = 0;
        continue;
      }
    }
    int b[16], d[16];
    for (int k = 0; k < 16; ++k) {
      const int q = p[off[k]];
      b[k] = q > v ? q - v : 0;
      d[k] = v > q ? v - q : 0;
    }
    int best = 0;
    for (int i = 0; i < 16; ++i) {
      int mb = 255, md = 255;
      for (int j = 0; j < 9; ++j) {
        const int k = (i + j) & 15;
        mb = b[k] < mb ? b[k] : mb;
        md = d[k] < md ? d[k] : md;
      }
      best = mb > best ? mb : best;
      best = md > best ? md : best;
    }
    out[x] = static_cast<std::uint8_t>(best > threshold ? best - 1 : 0);
  }
}

}  // namespace quadnav::features::detail
