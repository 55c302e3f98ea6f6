/// @file
/// Library version (see config.hpp for the macros).
#pragma once

#include "quadnav/config.hpp"

namespace quadnav {

/// The version the headers were released as: `QUADNAV_VERSION` as a string.
inline constexpr const char* version_string() noexcept { return "0.1.0"; }

}  // namespace quadnav
