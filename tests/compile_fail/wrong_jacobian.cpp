// Compile-fail test of the EKF's compile-time dimensions (fmt's expect_compile idiom).
// Built twice by tests/compile_fail/CMakeLists.txt: without QUADNAV_EXPECT_ERROR it must
// compile (the OK twin, so a typo cannot make the test pass); with it, the measurement model's
// Jacobian is 2x3 while the state has 4 dimensions, and the build must fail.
#include "quadnav/filter/ekf.hpp"

namespace {
struct pos2 : quadnav::filter::measurement_model<pos2, double, 4, 2> {
#if defined(QUADNAV_EXPECT_ERROR)
  using wrong_jacobian_t = Eigen::Matrix<double, 2, 3>;  // wrong: must be 2 x 4
  meas_t h(const state_t& x, wrong_jacobian_t& H) const {
#else
  meas_t h(const state_t& x, jacobian_t& H) const {
#endif
      H.setZero();
  H(0, 0) = 1.0;
  H(1, 1) = 1.0;
  return x.head<2>();
}
};  // namespace
}  // namespace

int main() {
  quadnav::filter::ekf<double, 4> f;
  pos2 m;
  const quadnav::status s = f.update(m, Eigen::Vector2d(1.0, 2.0), Eigen::Matrix2d::Identity());
  return s.ok() ? 0 : 1;
}
