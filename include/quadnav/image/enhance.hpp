/// @file
/// The enhancement policy interface shared by the image and feature modules.
///
/// An enhancement policy is a default-constructible class with
///
///     quadnav::status apply(quadnav::const_gray8_view in, quadnav::gray8_view out) noexcept;
///     static constexpr const char* name;
///
/// `apply` writes `out` (same size as `in`; `in` and `out` may be the same pixels) and must not
/// allocate. The ORB extractor takes such a policy as a template parameter and applies it once to
/// pyramid level 0. The adaptive gamma corrections (image/agc.hpp) are policies of this kind.
#pragma once

#include <cstring>
#include <type_traits>
#include <utility>

#include "quadnav/core/status.hpp"
#include "quadnav/image/view.hpp"

namespace quadnav::image {

/// Checks the contract every enhancement shares: valid 8-bit views of equal size, and either the
/// same pixels (in place) or no overlap at all.
inline status check_enhance_views(const_gray8_view in, gray8_view out) noexcept {
  QUADNAV_TRY(in.validate());
  QUADNAV_TRY(const_gray8_view(out).validate());
  if (in.width() != out.width() || in.height() != out.height()) {
    return status(errc::bad_size, "enhancement input and output differ in size");
  }
  if (!same_pixels(in, out) && overlaps(in, out)) {
    return status(errc::invalid_argument, "enhancement input and output overlap but differ");
  }
  return status::success();
}

/// The identity: copies `in` to `out` (nothing when in place).
struct no_enhancement {
  static constexpr const char* name = "none";
  status apply(const_gray8_view in, gray8_view out) noexcept {
    QUADNAV_TRY(check_enhance_views(in, out));
    if (same_pixels(in, out)) return status::success();
    for (int y = 0; y < in.height(); ++y)
      std::memcpy(out.row(y), in.row(y), static_cast<std::size_t>(in.width()));
    return status::success();
  }
};

/// Detects the enhancement policy shape (C++17 detection idiom).
template <class P, class = void>
struct is_enhancement_policy : std::false_type {};
template <class P>
struct is_enhancement_policy<
    P, std::void_t<decltype(std::declval<P&>().apply(std::declval<const_gray8_view>(),
                                                     std::declval<gray8_view>())),
                   decltype(P::name)>>
    : std::is_same<decltype(std::declval<P&>().apply(std::declval<const_gray8_view>(),
                                                     std::declval<gray8_view>())),
                   status> {};
template <class P>
inline constexpr bool is_enhancement_policy_v = is_enhancement_policy<P>::value;

static_assert(is_enhancement_policy_v<no_enhancement>);

}  // namespace quadnav::image
