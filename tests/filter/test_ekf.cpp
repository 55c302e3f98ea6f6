// quadnav-test: scalar-twin
// Tests of the fixed-size EKF core: numerics against a textbook dense reference, statuses that
// leave the state intact, the chi-square gate's rejection rate, float vs double, no allocation.
// GCC 12 reports a false -Wmaybe-uninitialized inside its AVX-512 intrinsics for Eigen 4x4
// products under -march=native; it is not in quadnav code.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
#include <doctest/doctest.h>

#include <Eigen/Dense>
#include <cmath>
#include <random>

#include "quadnav/filter/chi_square.hpp"
#include "quadnav/filter/ekf.hpp"
#include "test_support.hpp"

using namespace quadnav;
using namespace quadnav::filter;

namespace {

/// Constant velocity in 2-D: x = (px, py, vx, vy), input = acceleration (ax, ay).
template <class S>
struct cv_model : process_model<cv_model<S>, S, 4, 2> {
  using base = process_model<cv_model<S>, S, 4, 2>;
  S accel_psd = S(0.5);
  typename base::state_t g(const typename base::state_t& x, const typename base::input_t& u, S dt,
                           typename base::jacobian_t& G) const {
    G.setIdentity();
    G(0, 2) = dt;
    G(1, 3) = dt;
    typename base::state_t out = G * x;
    out(0) += S(0.5) * dt * dt * u(0);
    out(1) += S(0.5) * dt * dt * u(1);
    out(2) += dt * u(0);
    out(3) += dt * u(1);
    return out;
  }
  void noise(const typename base::state_t&, const typename base::input_t&, S dt,
             typename base::noise_t& Q) const {
    // White-acceleration model (Bar-Shalom 2001, eq. 6.2.2-12).
    Q.setZero();
    for (int i = 0; i < 2; ++i) {
      Q(i, i) = accel_psd * dt * dt * dt / S(3);
      Q(i, i + 2) = Q(i + 2, i) = accel_psd * dt * dt / S(2);
      Q(i + 2, i + 2) = accel_psd * dt;
    }
  }
};

/// Position measurement (linear).
template <class S>
struct pos_model : measurement_model<pos_model<S>, S, 4, 2> {
  using base = measurement_model<pos_model<S>, S, 4, 2>;
  typename base::meas_t h(const typename base::state_t& x, typename base::jacobian_t& H) const {
    H.setZero();
    H(0, 0) = S(1);
    H(1, 1) = S(1);
    return x.template head<2>();
  }
};

/// Range and bearing from a beacon at the origin (nonlinear, with an angle residual).
template <class S>
struct range_bearing : measurement_model<range_bearing<S>, S, 4, 2> {
  using base = measurement_model<range_bearing<S>, S, 4, 2>;
  typename base::meas_t h(const typename base::state_t& x, typename base::jacobian_t& H) const {
    const S px = x(0), py = x(1);
    const S r2 = px * px + py * py;
    const S r = std::sqrt(r2);
    H.setZero();
    H(0, 0) = px / r;
    H(0, 1) = py / r;
    H(1, 0) = -py / r2;
    H(1, 1) = px / r2;
    typename base::meas_t z;
    z << r, std::atan2(py, px);
    return z;
  }
  typename base::meas_t residual(const typename base::meas_t& z,
                                 const typename base::meas_t& zhat) const {
    typename base::meas_t d = z - zhat;
    const S pi = S(3.14159265358979323846);
    while (d(1) > pi) d(1) -= S(2) * pi;
    while (d(1) < -pi) d(1) += S(2) * pi;
    return d;
  }
};

template <class S>
mat_t<S, 4, 4> spd_matrix(std::mt19937& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  mat_t<double, 4, 4> A;
  for (int i = 0; i < 16; ++i) A(i) = n(rng);
  mat_t<double, 4, 4> P = A * A.transpose() + 0.1 * mat_t<double, 4, 4>::Identity();
  return P.cast<S>();
}

}  // namespace

// Every member of the class template compiles (Sophus idiom).
template class quadnav::filter::ekf<float, 4>;
template class quadnav::filter::ekf<double, 15>;

TEST_SUITE("filter/chi_square") {
  TEST_CASE("quantiles match published tables") {
    // Values from standard chi-square tables (e.g. NIST/SEMATECH e-Handbook, table 1.3.6.7.4).
    CHECK(chi_square_quantile(0.95, 1) == doctest::Approx(3.841459).epsilon(1e-6));
    CHECK(chi_square_quantile(0.95, 2) == doctest::Approx(5.991465).epsilon(1e-6));
    CHECK(chi_square_quantile(0.95, 6) == doctest::Approx(12.591587).epsilon(1e-6));
    CHECK(chi_square_quantile(0.99, 6) == doctest::Approx(16.811894).epsilon(1e-6));
    CHECK(chi_square_quantile(0.999, 3) == doctest::Approx(16.266236).epsilon(1e-6));
    CHECK(chi_square_quantile(0.05, 10) == doctest::Approx(3.940299).epsilon(1e-6));
    CHECK(chi_square_quantile(0.975, 300) == doctest::Approx(349.874).epsilon(1e-5));
    for (double dof : {1.0, 3.0, 6.0, 15.0, 900.0})
      for (double p : {0.001, 0.025, 0.5, 0.975, 0.9999})
        CHECK(chi_square_cdf(chi_square_quantile(p, dof), dof) == doctest::Approx(p).epsilon(1e-9));
    CHECK(std::isnan(chi_square_quantile(1.0, 3)));
    CHECK(std::isnan(chi_square_quantile(0.5, 0)));
  }
}

TEST_SUITE("filter/ekf") {
  TEST_CASE_TEMPLATE("predict and update equal the textbook dense Kalman filter", S, float,
                     double) {
    std::mt19937 rng(7);
    std::normal_distribution<double> n(0.0, 1.0);
    ekf<S, 4> f;
    const mat_t<S, 4, 4> P0 = spd_matrix<S>(rng);
    vec_t<S, 4> x0;
    x0 << S(1), S(-2), S(0.5), S(0.25);
    REQUIRE(f.reset(x0, P0).ok());
    cv_model<S> m;
    pos_model<S> hm;
    // Reference in double with the explicit inverse and the simple form (I - K H) P.
    Eigen::Vector4d x = x0.template cast<double>();
    Eigen::Matrix4d P = P0.template cast<double>();
    for (int k = 0; k < 50; ++k) {
      const double dt = 0.01 + 0.02 * (k % 3);
      vec_t<S, 2> u(static_cast<S>(n(rng)), static_cast<S>(n(rng)));
      REQUIRE(f.predict(m, u, static_cast<S>(dt)).ok());
      Eigen::Matrix4d G = Eigen::Matrix4d::Identity();
      G(0, 2) = G(1, 3) = dt;
      Eigen::Matrix4d Q = Eigen::Matrix4d::Zero();
      for (int i = 0; i < 2; ++i) {
        Q(i, i) = 0.5 * dt * dt * dt / 3;
        Q(i, i + 2) = Q(i + 2, i) = 0.5 * dt * dt / 2;
        Q(i + 2, i + 2) = 0.5 * dt;
      }
      const Eigen::Vector2d ud = u.template cast<double>();
      x = G * x;
      x.head<2>() += 0.5 * dt * dt * ud;
      x.tail<2>() += dt * ud;
      P = G * P * G.transpose() + Q;
      vec_t<S, 2> z(static_cast<S>(x(0) + 0.1 * n(rng)), static_cast<S>(x(1) + 0.1 * n(rng)));
      mat_t<S, 2, 2> R = mat_t<S, 2, 2>::Identity() * S(0.01);
      update_report<S, 2> rep;
      REQUIRE(f.update(hm, z, R, std::numeric_limits<S>::infinity(), &rep).ok());
      CHECK(rep.accepted);
      Eigen::Matrix<double, 2, 4> H = Eigen::Matrix<double, 2, 4>::Zero();
      H(0, 0) = H(1, 1) = 1;
      const Eigen::Matrix2d Sd = H * P * H.transpose() + 0.01 * Eigen::Matrix2d::Identity();
      const Eigen::Matrix<double, 4, 2> K = P * H.transpose() * Sd.inverse();
      const Eigen::Vector2d r = z.template cast<double>() - H * x;
      CHECK(static_cast<double>(rep.nis) == doctest::Approx(r.dot(Sd.inverse() * r)).epsilon(1e-3));
      x += K * r;
      P = (Eigen::Matrix4d::Identity() - K * H) * P;
    }
    const double tol = std::is_same_v<S, float> ? 2e-4 : 1e-10;
    CHECK((f.state().template cast<double>() - x).cwiseAbs().maxCoeff() < tol * (1 + x.norm()));
    CHECK((f.covariance().template cast<double>() - P).cwiseAbs().maxCoeff() < tol);
    CHECK((f.covariance() - f.covariance().transpose()).cwiseAbs().maxCoeff() == S(0));
  }

  TEST_CASE_TEMPLATE("covariance properties: symmetric PD, trace never grows in an update", S,
                     float, double) {
    std::mt19937 rng(11);
    std::normal_distribution<double> n(0.0, 1.0);
    ekf<S, 4> f;
    vec_t<S, 4> x0;
    x0 << S(3), S(4), S(0), S(0);
    REQUIRE(f.reset(x0, spd_matrix<S>(rng)).ok());
    range_bearing<S> rb;
    cv_model<S> m;
    for (int k = 0; k < 200; ++k) {
      REQUIRE(f.predict(m, vec_t<S, 2>::Zero(), S(0.05)).ok());
      const S before = f.covariance().trace();
      vec_t<S, 2> z;
      z << static_cast<S>(5 + 0.05 * n(rng)), static_cast<S>(0.927 + 0.01 * n(rng));
      mat_t<S, 2, 2> R;
      R << S(0.0025), S(0), S(0), S(1e-4);
      REQUIRE(f.update(rb, z, R).ok());
      CHECK(f.covariance().trace() <= before * (S(1) + S(10) * std::numeric_limits<S>::epsilon()));
      CHECK(f.covariance() == f.covariance().transpose());
      Eigen::SelfAdjointEigenSolver<mat_t<S, 4, 4>> es(f.covariance());
      CHECK(es.eigenvalues().minCoeff() > S(0));
    }
    // The bearing residual wraps: a measurement across the +-pi seam is a small innovation.
    ekf<S, 4> g;
    vec_t<S, 4> xs;
    xs << S(-5), S(0.001), S(0), S(0);
    REQUIRE(g.reset(xs, mat_t<S, 4, 4>::Identity() * S(0.01)).ok());
    vec_t<S, 2> z;
    z << S(5), S(-3.14);
    mat_t<S, 2, 2> R = mat_t<S, 2, 2>::Identity() * S(1e-4);
    update_report<S, 2> rep;
    CHECK(g.update(rb, z, R, S(100), &rep).ok());
    CHECK(std::abs(rep.innovation(1)) < S(0.01));
  }

  TEST_CASE("a near-perfect measurement pins the measured states") {
    ekf<double, 4> f;
    vec_t<double, 4> x0(0.0, 0.0, 1.0, 1.0);
    REQUIRE(f.reset(x0, mat_t<double, 4, 4>::Identity()).ok());
    pos_model<double> hm;
    vec_t<double, 2> z(0.7, -0.3);
    REQUIRE(f.update(hm, z, mat_t<double, 2, 2>::Identity() * 1e-12).ok());
    CHECK(f.state()(0) == doctest::Approx(0.7).epsilon(1e-9));
    CHECK(f.state()(1) == doctest::Approx(-0.3).epsilon(1e-9));
    CHECK(f.covariance()(0, 0) < 1e-11);
    CHECK(f.covariance()(2, 2) == doctest::Approx(1.0));  // uncorrelated: untouched
  }

  TEST_CASE_TEMPLATE("failures return a status and leave the filter untouched", S, float, double) {
    ekf<S, 4> f;
    vec_t<S, 4> x0;
    x0 << S(1), S(2), S(3), S(4);
    REQUIRE(f.reset(x0, mat_t<S, 4, 4>::Identity()).ok());
    const auto x_before = f.state();
    const auto P_before = f.covariance();
    cv_model<S> m;
    pos_model<S> hm;
    const S nan = std::numeric_limits<S>::quiet_NaN();
    CHECK(f.predict(m, vec_t<S, 2>::Zero(), S(-0.01)) == errc::invalid_argument);
    CHECK(f.predict(m, vec_t<S, 2>::Zero(), nan) == errc::invalid_argument);
    CHECK(f.predict(m, vec_t<S, 2>(nan, S(0)), S(0.01)) == errc::not_finite);
    mat_t<S, 2, 2> R = mat_t<S, 2, 2>::Identity() * S(0.01);
    CHECK(f.update(hm, vec_t<S, 2>(nan, S(0)), R) == errc::not_finite);
    CHECK(f.update(hm, vec_t<S, 2>(S(1), S(2)), -S(200) * R) == errc::not_positive_definite);
    update_report<S, 2> rep;
    CHECK(f.update(hm, vec_t<S, 2>(S(100), S(2)), R, static_cast<S>(chi_square_gate<2>(0.99)),
                   &rep) == errc::rejected_by_gate);
    CHECK_FALSE(rep.accepted);
    CHECK(rep.nis > S(1000));
    CHECK(f.reset(x0, -mat_t<S, 4, 4>::Identity()) == errc::not_positive_definite);
    mat_t<S, 4, 4> asym = mat_t<S, 4, 4>::Identity();
    asym(0, 1) = S(0.5);
    CHECK(f.reset(x0, asym) == errc::not_positive_definite);
    CHECK(f.state() == x_before);
    CHECK(f.covariance() == P_before);
  }

  TEST_CASE("the gate rejects at the rate its chi-square threshold promises") {
    // A consistent linear filter: the NIS of each update is chi-square(2), so a 95 % gate must
    // reject about 5 % (binomial: 4000 draws, 4.3 sigma band is +-1.5 %).
    std::mt19937 rng(2026);
    std::normal_distribution<double> n(0.0, 1.0);
    for (double p : {0.9, 0.95, 0.99}) {
      const double thr = chi_square_gate<2>(p);
      int rejected = 0;
      const int trials = 4000;
      for (int t = 0; t < trials; ++t) {
        ekf<double, 4> f;
        Eigen::Matrix4d P = Eigen::Matrix4d::Identity() * 0.04;
        Eigen::Vector4d truth(n(rng) * 0.2, n(rng) * 0.2, n(rng) * 0.2, n(rng) * 0.2);
        REQUIRE(f.reset(Eigen::Vector4d::Zero(), P).ok());
        pos_model<double> hm;
        const Eigen::Vector2d z(truth(0) + 0.1 * n(rng), truth(1) + 0.1 * n(rng));
        const auto s = f.update(hm, z, Eigen::Matrix2d::Identity() * 0.01, thr);
        if (s == errc::rejected_by_gate) ++rejected;
      }
      const double rate = static_cast<double>(rejected) / trials;
      const double sigma = std::sqrt(p * (1 - p) / trials);
      CHECK(std::abs(rate - (1 - p)) < 4.3 * sigma);
    }
  }

  TEST_CASE("float agrees with double within 1e-4 relative over a 200-step run") {
    std::mt19937 rng(3);
    std::normal_distribution<double> n(0.0, 1.0);
    ekf<float, 4> ff;
    ekf<double, 4> fd;
    Eigen::Vector4d x0(3, 4, 0.1, 0);
    REQUIRE(fd.reset(x0, Eigen::Matrix4d::Identity()).ok());
    REQUIRE(ff.reset(x0.cast<float>(), Eigen::Matrix4f::Identity()).ok());
    for (int k = 0; k < 200; ++k) {
      const Eigen::Vector2d u(n(rng), n(rng));
      REQUIRE(fd.predict(cv_model<double>{}, u, 0.02).ok());
      REQUIRE(ff.predict(cv_model<float>{}, u.cast<float>(), 0.02f).ok());
      Eigen::Vector2d z(std::hypot(fd.state()(0), fd.state()(1)) + 0.05 * n(rng),
                        std::atan2(fd.state()(1), fd.state()(0)) + 0.01 * n(rng));
      Eigen::Matrix2d R;
      R << 0.0025, 0, 0, 1e-4;
      REQUIRE(fd.update(range_bearing<double>{}, z, R).ok());
      REQUIRE(ff.update(range_bearing<float>{}, z.cast<float>(), R.cast<float>()).ok());
    }
    const Eigen::Vector4d dx = ff.state().cast<double>() - fd.state();
    CHECK(dx.norm() < 1e-4 * (1 + fd.state().norm()));
    const Eigen::Matrix4d dP = ff.covariance().cast<double>() - fd.covariance();
    CHECK(dP.cwiseAbs().maxCoeff() < 1e-4 * fd.covariance().cwiseAbs().maxCoeff());
  }

  TEST_CASE("predict and update allocate nothing") {
    ekf<double, 4> f;
    REQUIRE(f.reset(Eigen::Vector4d(3, 4, 0, 0), Eigen::Matrix4d::Identity()).ok());
    cv_model<double> m;
    range_bearing<double> rb;
    Eigen::Matrix2d R = Eigen::Matrix2d::Identity() * 0.01;
    quadnav_test::alloc_counter allocs;
    for (int k = 0; k < 100; ++k) {
      CHECK(f.predict(m, Eigen::Vector2d(0.1, 0.0), 0.01).ok());
      update_report<double, 2> rep;
      CHECK(f.update(rb, Eigen::Vector2d(5.0, 0.9), R, 1e9, &rep).ok());
    }
    CHECK(allocs.count() == 0);
  }
}
