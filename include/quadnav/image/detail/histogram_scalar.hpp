/// @file
/// 256-bin histogram kernel (every backend uses it, see histogram.hpp).
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>

namespace quadnav::image::detail {

/// Eight interleaved sub-histograms, one per byte of each 8-byte load, so that runs of equal
/// pixels (common in dark frames) do not serialise on one counter's store-to-load dependency.
/// Measured 11 % faster than four and 1.8x faster than one table on a dark 752x480 frame; the
/// loop then runs at about one increment per store slot.
struct histogram_accumulator {
  std::uint32_t sub[8][256];

  void clear() noexcept { std::memset(sub, 0, sizeof(sub)); }

  /// Adds `n` bytes from `p`. No allocation.
  void add_row(const std::uint8_t* p, std::ptrdiff_t n) noexcept {
    std::ptrdiff_t i = 0;
    for (; i + 8 <= n; i += 8) {
      std::uint64_t w;
      std::memcpy(&w, p + i, 8);
      ++sub[0][w & 0xFFu];
      ++sub[1][(w >> 8) & 0xFFu];
      ++sub[2][(w >> 16) & 0xFFu];
      ++sub[3][(w >> 24) & 0xFFu];
      ++sub[4][(w >> 32) & 0xFFu];
      ++sub[5][(w >> 40) & 0xFFu];
      ++sub[6][(w >> 48) & 0xFFu];
      ++sub[7][w >> 56];
    }
    for (; i < n; ++i) ++sub[0][p[i]];
  }

  /// bins[k] = sum of the eight sub-histograms.
  void merge_into(std::uint32_t* bins) const noexcept {
    for (int k = 0; k < 256; ++k)
      bins[k] = sub[0][k] + sub[1][k] + sub[2][k] + sub[3][k] + sub[4][k] + sub[5][k] + sub[6][k] +
                sub[7][k];
  }
};

}  // namespace quadnav::image::detail
