/// @file
/// Umbrella header: includes every public module. Convenient for tools and tests; firmware
/// should include only the headers it uses.
#pragma once

#include "quadnav/config.hpp"
#include "quadnav/core/assert.hpp"
#include "quadnav/core/span.hpp"
#include "quadnav/core/static_vector.hpp"
#include "quadnav/core/status.hpp"
#include "quadnav/image/enhance.hpp"
#include "quadnav/image/view.hpp"
#include "quadnav/simd/backend.hpp"
#include "quadnav/version.hpp"
