// A test-local omnidirectional kinematic robot: integrates body-frame (vx, vy, yaw_rate)
// commands exactly for a constant twist over each step (the motion is an arc), so the tests of
// the tracker do not depend on the simulator's gait model.
#pragma once

#include <cmath>

#include "quadnav/control/pure_pursuit.hpp"

namespace control_test {

inline quadnav::control::pose2d integrate(const quadnav::control::pose2d& p,
                                          const quadnav::control::body_command& u, double dt) {
  // Exact SE(2) exponential of the twist (vx, vy, w) * dt.
  const double th = u.yaw_rate * dt;
  double a = 1.0, b = 0.0;  // sin(th)/th and (1 - cos th)/th
  if (std::fabs(th) > 1e-9) {
    a = std::sin(th) / th;
    b = (1.0 - std::cos(th)) / th;
  } else {
    b = th / 2.0;
  }
  const double lx = (a * u.vx - b * u.vy) * dt;  // displacement in the start body frame
  const double ly = (b * u.vx + a * u.vy) * dt;
  const double c = std::cos(p.yaw), s = std::sin(p.yaw);
  quadnav::control::pose2d q;
  q.x = p.x + c * lx - s * ly;
  q.y = p.y + s * lx + c * ly;
  q.yaw = quadnav::control::wrap_angle(p.yaw + th);
  return q;
}

}  // namespace control_test
