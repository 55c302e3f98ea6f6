/// @file
/// 256-entry byte lookup tables (`lut8`) and their application to 8-bit images.
///
/// `apply_lut<Backend>` maps every pixel through the table. Backends (simd/backend.hpp): scalar
/// (the definition), SSE4.1 and AVX2 (`pshufb` on 16-entry slices, detail/lut_sse.hpp,
/// detail/lut_avx2.hpp) and NEON (`tbl`/`tbx` on 64-entry slices, detail/lut_neon.hpp); all are
/// exact table lookups, so every backend equals the scalar one bit for bit.
#pragma once

#include <cstddef>
#include <cstdint>
#include <type_traits>

#include "quadnav/core/status.hpp"
#include "quadnav/image/detail/lut_avx2.hpp"
#include "quadnav/image/detail/lut_neon.hpp"
#include "quadnav/image/detail/lut_scalar.hpp"
#include "quadnav/image/detail/lut_sse.hpp"
#include "quadnav/image/view.hpp"
#include "quadnav/simd/backend.hpp"

namespace quadnav::image {

/// A byte-to-byte table. Aggregate; 64-byte aligned so that SIMD backends load whole slices.
struct alignas(64) lut8 {
  std::uint8_t v[256];

  std::uint8_t operator[](int i) const noexcept { return v[static_cast<std::uint8_t>(i)]; }
  std::uint8_t& operator[](int i) noexcept { return v[static_cast<std::uint8_t>(i)]; }
  const std::uint8_t* data() const noexcept { return v; }

  /// The identity table (v[i] = i).
  static constexpr lut8 identity() noexcept {
    lut8 t{};
    for (int i = 0; i < 256; ++i) t.v[i] = static_cast<std::uint8_t>(i);
    return t;
  }
  /// True when v[i] <= v[i+1] for every i.
  constexpr bool is_monotonic() const noexcept {
    for (int i = 0; i < 255; ++i)
      if (v[i] > v[i + 1]) return false;
    return true;
  }
};

/// Maps `n` bytes of one row through `table` with backend `Backend` (a tag from
/// simd/backend.hpp that must be available in this translation unit). `in == out` allowed.
template <class Backend = simd::best_backend>
inline void lut_row(const std::uint8_t* in, std::uint8_t* out, std::ptrdiff_t n,
                    const lut8& table) noexcept {
  static_assert(simd::is_available_v<Backend>, "this SIMD backend is not compiled in");
  if constexpr (std::is_same_v<Backend, simd::scalar_t>) {
    detail::lut_row_scalar(in, out, n, table.v);
  }
#if QUADNAV_HAS_SSE
  else if constexpr (std::is_same_v<Backend, simd::sse_t>) {
    detail::lut_row_sse(in, out, n, table.v);
  }
#endif
#if QUADNAV_HAS_AVX2 && QUADNAV_HAS_SSE
  else if constexpr (std::is_same_v<Backend, simd::avx2_t>) {
    detail::lut_row_avx2(in, out, n, table.v);
  }
#endif
#if QUADNAV_HAS_NEON
  else if constexpr (std::is_same_v<Backend, simd::neon_t>) {
    detail::lut_row_neon(in, out, n, table.v);
  }
#endif
}

/// out(x, y) = table[in(x, y)].
///
/// Preconditions (checked, reported as a status; nothing is written on failure): both views are
/// valid, of equal size, and either the very same pixels (in place) or disjoint. Strides may
/// differ and may hold padding; bytes between `width` and `stride` are never read or written.
/// No allocation.
template <class Backend = simd::best_backend>
inline status apply_lut(const_gray8_view in, gray8_view out, const lut8& table) noexcept {
  QUADNAV_TRY(in.validate());
  QUADNAV_TRY(const_gray8_view(out).validate());
  if (in.width() != out.width() || in.height() != out.height()) {
    return status(errc::bad_size, "LUT input and output differ in size");
  }
  if (!same_pixels(in, out) && overlaps(in, out)) {
    return status(errc::invalid_argument, "LUT input and output overlap but differ");
  }
  const std::ptrdiff_t w = in.width();
  if (in.stride() == w && out.stride() == w) {  // packed: one long row
    lut_row<Backend>(in.data(), out.data(), w * in.height(), table);
    return status::success();
  }
  for (int y = 0; y < in.height(); ++y) lut_row<Backend>(in.row(y), out.row(y), w, table);
  return status::success();
}

}  // namespace quadnav::image
