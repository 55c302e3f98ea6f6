/// @file
/// Keypoint orientation by the intensity centroid (Rosin 1999; Rublee et al. 2011, eq. 2-3) over
/// the circular patch of ORB-SLAM and OpenCV ORB, and OpenCV's fastAtan2 polynomial.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>

#include "quadnav/features/detail/fp_barrier.hpp"

namespace quadnav::features::detail {

/// Half widths of the circular patch of radius `half` (15 for a 31-pixel patch): row v spans
/// [-umax[v], umax[v]]. Built as ORB-SLAM and OpenCV build it, symmetric about the diagonal.
inline void circular_patch(int half, int* umax) noexcept {
  const int vmax = static_cast<int>(std::floor(half * std::sqrt(2.0) / 2 + 1));
  const int vmin = static_cast<int>(std::ceil(half * std::sqrt(2.0) / 2));
  const double hp2 = static_cast<double>(half) * half;
  for (int v = 0; v <= vmax; ++v)
    umax[v] = static_cast<int>(std::lround(std::sqrt(hp2 - static_cast<double>(v) * v)));
  for (int v = half, v0 = 0; v >= vmin; --v) {
    while (umax[v0] == umax[v0 + 1]) ++v0;
    umax[v] = v0;
    ++v0;
  }
}

/// Image moments m10 (sum u I) and m01 (sum v I) over the circular patch at `center`.
inline void patch_moments(const std::uint8_t* center, std::ptrdiff_t stride, const int* umax,
                          int half, int& m10, int& m01) noexcept {
  int a = 0, b = 0;
  for (int u = -half; u <= half; ++u) a += u * center[u];
  for (int v = 1; v <= half; ++v) {
    int vsum = 0;
    const int d = umax[v];
    const std::uint8_t* up = center - v * stride;
    const std::uint8_t* dn = center + v * stride;
    for (int u = -d; u <= d; ++u) {
      const int p = dn[u], m = up[u];
      vsum += p - m;
      a += u * (p + m);
    }
    b += v * vsum;
  }
  m10 = a;
  m01 = b;
}

/// OpenCV's `cv::fastAtan2` (degrees in [0, 360), about 0.3 degree accuracy), written out so that
/// angles equal OpenCV's and ORB-SLAM's bit for bit (the products are not fused).
inline float fast_atan2_deg(float y, float x) noexcept {
  constexpr float k = static_cast<float>(180.0 / 3.14159265358979323846);
  const float p1 = 0.9997878412794807f * k, p3 = -0.3258083974640975f * k,
              p5 = 0.1555786518463281f * k, p7 = -0.04432655554792128f * k;
  const float eps = static_cast<float>(2.220446049250313e-16);
  const float ax = std::fabs(x), ay = std::fabs(y);
  const bool flat = ax >= ay;
  float c = flat ? ay / (ax + eps) : ax / (ay + eps);
  float c2 = c * c;
  QUADNAV_FP_BARRIER(c2);
  float t = p7 * c2;
  QUADNAV_FP_BARRIER(t);
  t = t + p5;
  t = t * c2;
  QUADNAV_FP_BARRIER(t);
  t = t + p3;
  t = t * c2;
  QUADNAV_FP_BARRIER(t);
  t = t + p1;
  float a = t * c;
  QUADNAV_FP_BARRIER(a);
  if (!flat) a = 90.f - a;
  if (x < 0) a = 180.f - a;
  if (y < 0) a = 360.f - a;
  return a;
}

}  // namespace quadnav::features::detail
