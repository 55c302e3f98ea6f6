/// @file
/// Byte LUT apply, scalar backend: the definition of the result for every other backend.
#pragma once

#include <cstddef>
#include <cstdint>

namespace quadnav::image::detail {

/// out[i] = table[in[i]] for i in [0, n). `in == out` is allowed (each byte is read before it is
/// written); partial overlap is not. No allocation.
inline void lut_row_scalar(const std::uint8_t* in, std::uint8_t* out, std::ptrdiff_t n,
                           const std::uint8_t* table) noexcept {
  std::ptrdiff_t i = 0;
  for (; i + 4 <= n; i += 4) {
    const std::uint8_t a = table[in[i]];
    const std::uint8_t b = table[in[i + 1]];
    const std::uint8_t c = table[in[i + 2]];
    const std::uint8_t d = table[in[i + 3]];
    out[i] = a;
    out[i + 1] = b;
    out[i + 2] = c;
    out[i + 3] = d;
  }
  for (; i < n; ++i) out[i] = table[in[i]];
}

}  // namespace quadnav::image::detail
