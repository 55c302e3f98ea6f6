/// @file
/// `rigid<S>`: a rigid transform a_T_b (SE(3)) as a unit quaternion and a translation, the pose
/// type of the fusion filter (camera poses, extrinsics, anchors). No allocation.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace quadnav::fusion {

/// A rigid transform a_T_b as rotation and translation.
template <class S>
struct rigid {
  Eigen::Quaternion<S> q = Eigen::Quaternion<S>::Identity();
  Eigen::Matrix<S, 3, 1> p = Eigen::Matrix<S, 3, 1>::Zero();
  rigid inverse() const noexcept {
    rigid r;
    r.q = q.conjugate();
    r.p = -(r.q * p);
    return r;
  }
  friend rigid operator*(const rigid& a, const rigid& b) noexcept {
    rigid r;
    r.q = (a.q * b.q).normalized();
    r.p = a.p + a.q * b.p;
    return r;
  }
};

}  // namespace quadnav::fusion
