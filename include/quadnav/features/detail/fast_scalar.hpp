/// @file
/// Scalar reference of the FAST-9 (16-pixel circle) score row; defines every backend's result.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>

namespace quadnav::features::detail {

/// The Bresenham circle of radius 3 in contiguous order: (dx, dy) for k = 0..15.
inline constexpr int fast_circle[16][2] = {{0, -3}, {1, -3},  {2, -2},  {3, -1}, {3, 0},  {3, 1},
                                           {2, 2},  {1, 3},   {0, 3},   {-1, 3}, {-2, 2}, {-3, 1},
                                           {-3, 0}, {-3, -1}, {-2, -2}, {-1, -3}};

/// Byte offsets of the circle for a row stride.
inline void fast_offsets(std::ptrdiff_t stride, std::ptrdiff_t off[16]) noexcept {
  for (int k = 0; k < 16; ++k) off[k] = fast_circle[k][1] * stride + fast_circle[k][0];
}

/// Bit i (0..15) is set when bits i, i+1, ..., i+8 (mod 16) of the 16-bit ring `m` are all set:
/// the starts of the arcs of 9 contiguous positions inside `m`. The ring doubled to 32 bits
/// makes the wrap-around a plain shift; three AND-shifts give runs of 2, 4 and 8, and the last
/// adds the ninth position.
constexpr unsigned fast_arc9_starts(unsigned m) noexcept {
  const unsigned w = (m & 0xFFFFu) | (m & 0xFFFFu) << 16;
  unsigned a = w & w >> 1;
  a &= a >> 2;
  a &= a >> 4;
  a &= w >> 8;
  return a & 0xFFFFu;
}

/// FAST-9 score minus 1 of a corner at `p` (circle offsets `off`): `starts` (nonzero) are the
/// starts of its arcs of 9 whose pixels all differ from the centre by more than the threshold,
/// brighter (`sign` 1) or darker (`sign` -1). The largest, over those arcs, of the smallest
/// difference, minus 1 (see fast9_row_scalar).
inline std::uint8_t fast9_corner_score(const std::uint8_t* p, const std::ptrdiff_t off[16],
                                       unsigned starts, int sign) noexcept {
  // Signed differences of the corner's polarity, the ring repeated so that arcs need no wrap.
  const int v = p[0];
  int e[24];
  for (int k = 0; k < 16; ++k) e[k] = sign * (static_cast<int>(p[off[k]]) - v);
  for (int k = 0; k < 8; ++k) e[16 + k] = e[k];
  int best = 0;
  for (int i = 0; starts != 0; ++i, starts >>= 1) {
    if ((starts & 1u) == 0) continue;
    int m = e[i];
    for (int j = 1; j < 9; ++j) m = e[i + j] < m ? e[i + j] : m;
    best = m > best ? m : best;
  }
  return static_cast<std::uint8_t>(best - 1);
}

/// FAST-9 score of pixels c[begin..end): with d = the largest, over the 16 arcs of 9 contiguous
/// circle pixels and both polarities, of the smallest saturated difference to the centre, the
/// pixel is a corner for every threshold t < d (all 9 differ by more than t), so its score is
/// d - 1, the largest such t. `out[x]` is that score when it is >= `threshold`, else 0.
///
/// The output is nonzero exactly when d > threshold, that is when some arc of 9 has all its
/// pixels q > v + threshold (or all q < v - threshold; v the centre). The row is computed in
/// blocks of 64 pixels, in three steps whose result is that definition:
///
/// 1. Masks. For every pixel, the 16-bit masks of the circle pixels with q > v + t and with
///    q < v - t (t = threshold), in 8-bit arithmetic with no branch: q > v + t as q > hi with
///    hi = min(v + t, 255) (when v + t > 255 neither holds) and q < v - t as q < lo with
///    lo = max(v - t, 0) (when v - t < 0 neither holds), each comparison a > b as the bit
///    min(max(a, b) - b, 1). This loop has no control flow, so compilers turn it into vector
///    code on every target.
/// 2. Corner test. The starts of the arcs of 9 set bits on each 16-bit ring (fast_arc9_starts,
///    with 16-bit rotations); the output is nonzero exactly when one of the two is nonzero.
///    Both cannot be: that would take 18 of the 16 pixels.
/// 3. Score, for the corners only. An arc outside the corner's starts has a pixel whose
///    saturated difference is <= threshold, and every arc among them has a smallest difference
///    > threshold, so d is the largest smallest difference over those arcs alone (the other
///    polarity never contributes); those differences are positive, so no saturation is needed.
///    Every other pixel is written 0.
inline void fast9_row_scalar(const std::uint8_t* c, std::ptrdiff_t stride, int begin, int end,
                             int threshold, std::uint8_t* out) noexcept {
  std::ptrdiff_t off[16];
  fast_offsets(stride, off);
  const auto t = static_cast<std::uint8_t>(threshold);
  const auto t_top = static_cast<std::uint8_t>(255 - threshold);
  constexpr int block = 64;
  std::uint16_t bright_starts[block], dark_starts[block];
  for (int x0 = begin; x0 < end; x0 += block) {
    const int n = end - x0 < block ? end - x0 : block;
    const std::uint8_t* const p0 = c + x0;
    const std::uint8_t* pk[16];
    for (int k = 0; k < 16; ++k) pk[k] = p0 + off[k];
    // Steps 1 and 2 for every pixel of the block, in 8- and 16-bit lanes with no branch.
    for (int i = 0; i < n; ++i) {
      const std::uint8_t v = p0[i];
      auto mn = [](std::uint8_t a, std::uint8_t b) { return a < b ? a : b; };
      auto mx = [](std::uint8_t a, std::uint8_t b) { return a > b ? a : b; };
      const auto hi = static_cast<std::uint8_t>(mn(v, t_top) + t);  // min(v + t, 255)
      const auto lo = static_cast<std::uint8_t>(mx(v, t) - t);      // max(v - t, 0)
      auto bright = [&](std::uint8_t q) {                           // 1 when q > v + t
        return mn(static_cast<std::uint8_t>(mx(q, hi) - hi), 1);
      };
      auto dark = [&](std::uint8_t q) {  // 1 when q < v - t
        return mn(static_cast<std::uint8_t>(lo - mn(q, lo)), 1);
      };
      std::uint8_t bl = 0, bh = 0, dl = 0, dh = 0;
      for (int k = 0; k < 8; ++k) {
        const std::uint8_t q = pk[k][i], r = pk[k + 8][i];
        bl = static_cast<std::uint8_t>(bl | bright(q) << k);
        bh = static_cast<std::uint8_t>(bh | bright(r) << k);
        dl = static_cast<std::uint8_t>(dl | dark(q) << k);
        dh = static_cast<std::uint8_t>(dh | dark(r) << k);
      }
      // fast_arc9_starts on the 16-bit ring with rotations (a 16-bit lane holds the ring).
      auto starts = [](std::uint16_t m) {
        auto rotr = [](std::uint16_t x, int r) {
          return static_cast<std::uint16_t>(x >> r | x << (16 - r));
        };
        std::uint16_t a = static_cast<std::uint16_t>(m & rotr(m, 1));
        a = static_cast<std::uint16_t>(a & rotr(a, 2));
        a = static_cast<std::uint16_t>(a & rotr(a, 4));
        return static_cast<std::uint16_t>(a & rotr(m, 8));
      };
      bright_starts[i] = starts(static_cast<std::uint16_t>(bl | bh << 8));
      dark_starts[i] = starts(static_cast<std::uint16_t>(dl | dh << 8));
    }
    // Step 3 for the corners only.
    std::uint8_t* const o = out + x0;
    std::memset(o, 0, static_cast<std::size_t>(n > 0 ? n : 0));  // n in [1, 64]; said for GCC
    for (int i = 0; i < n; ++i) {
      if (i + 4 <= n) {
        std::uint64_t wb, wd;
        std::memcpy(&wb, bright_starts + i, 8);
        std::memcpy(&wd, dark_starts + i, 8);
        if ((wb | wd) == 0) {
          i += 3;
          continue;
        }
      }
      if (bright_starts[i] != 0)
        o[i] = fast9_corner_score(p0 + i, off, bright_starts[i], 1);
      else if (dark_starts[i] != 0)
        o[i] = fast9_corner_score(p0 + i, off, dark_starts[i], -1);
    }
  }
}

}  // namespace quadnav::features::detail
