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
inline void fast9_row_scalar(const std::uint8_t* c, std::ptrdiff_t stride, int begin, int end,
                             int threshold, std::uint8_t* out) noexcept {
  std::ptrdiff_t off[16];
  fast_offsets(stride, off);
  for (int x = begin; x < end; ++x) {
    const std::uint8_t* p = c + x;
    const int v = p[0];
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
