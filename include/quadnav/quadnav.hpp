/// @file
/// The base every module builds on: configuration, version, core types (status, span,
/// static_vector, assertions), the image view and enhancement, and the SIMD backend query.
/// The other modules (features, vo, fusion, control, metrics, ...) are included on their own,
/// header by header (docs/ARCHITECTURE.md), so a firmware build pulls in only what it uses.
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
