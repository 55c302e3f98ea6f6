// Tests of the IMU model (eq. 13, Kalibr densities, discretisation) and the EuRoC csv reader.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored \
    "-Wmaybe-uninitialized"  // GCC 12 false positive in AVX-512 intrinsics
#endif
#include <doctest/doctest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

#include "quadnav/filter/chi_square.hpp"
#include "quadnav/imu/euroc_reader.hpp"
#include "quadnav/imu/imu_model.hpp"
#include "test_support.hpp"

using namespace quadnav;
using namespace quadnav::imu;

namespace {
std::string write_temp(const char* name, const std::string& text) {
  const std::string path = std::string("/tmp/quadnav_test_imu_") + name;
  std::ofstream(path) << text;
  return path;
}
std::size_t count_lines(const std::string& path) {
  std::ifstream in(path);
  std::size_t n = 0;
  std::string s;
  while (std::getline(in, s)) ++n;
  return n;
}
}  // namespace

TEST_SUITE("imu/model") {
  TEST_CASE("eq. 13 at rest and rotated: the accelerometer reads the reaction to gravity") {
    Eigen::Vector3d a, w;
    const Eigen::Vector3d g = gravity_world<double>();
    eq13_ideal<double>(Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero(),
                       Eigen::Vector3d::Zero(), g, Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero(),
                       a, w);
    CHECK(a.isApprox(Eigen::Vector3d(0, 0, 9.81)));
    // Rolled 90 degrees about x: the body's -y axis points up, so +9.81 appears on ... y.
    const Eigen::Matrix3d R =
        Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitX()).toRotationMatrix();
    eq13_ideal<double>(R, Eigen::Vector3d(1, 0, 0), Eigen::Vector3d(0.1, 0, 0), g,
                       Eigen::Vector3d(0.01, 0.02, 0.03), Eigen::Vector3d(0.001, 0, 0), a, w);
    // world up (0,0,1) in body coordinates is R^T e_z = (0, 1, 0).
    CHECK((a - Eigen::Vector3d(1.01, 9.81 + 0.02, 0.03)).norm() < 1e-12);
    CHECK((w - Eigen::Vector3d(0.101, 0, 0)).norm() < 1e-15);
  }

  TEST_CASE(
      "Kalibr densities: the yaml reader agrees with the EuRoC sensor.yaml datasheet values") {
    const auto d = read_kalibr_imu_yaml(
        quadnav_test::test_data("euroc/calibration/kalibr_imu_chain.yaml").c_str());
    REQUIRE(d.has_value());
    // The same numbers as printed in EuRoC's own imu0/sensor.yaml (a second, independent copy).
    std::ifstream in(quadnav_test::test_data("euroc/V1_01_easy_mini/mav0/imu0/sensor.yaml"));
    REQUIRE(in.good());
    std::string line;
    int matched = 0;
    while (std::getline(in, line)) {
      auto value = [&](const char* key) { return std::stod(line.substr(std::strlen(key) + 1)); };
      if (line.rfind("gyroscope_noise_density:", 0) == 0) {
        CHECK(value("gyroscope_noise_density") == d->gyro_noise_density);
        ++matched;
      }
      if (line.rfind("gyroscope_random_walk:", 0) == 0) {
        CHECK(value("gyroscope_random_walk") == d->gyro_random_walk);
        ++matched;
      }
      if (line.rfind("accelerometer_noise_density:", 0) == 0) {
        CHECK(value("accelerometer_noise_density") == d->accel_noise_density);
        ++matched;
      }
      if (line.rfind("accelerometer_random_walk:", 0) == 0) {
        CHECK(value("accelerometer_random_walk") == d->accel_random_walk);
        ++matched;
      }
    }
    CHECK(matched == 4);
    CHECK(read_kalibr_imu_yaml("/nonexistent/imu.yaml").error() == errc::io_error);
    const std::string bad = write_temp("bad.yaml", "imu0:\n  accelerometer_noise_density: -1\n");
    CHECK(read_kalibr_imu_yaml(bad.c_str()).error() == errc::parse_error);
    const std::string missing =
        write_temp("missing.yaml", "imu0:\n  accelerometer_noise_density: 1e-3\n");
    CHECK(read_kalibr_imu_yaml(missing.c_str()).error() == errc::parse_error);
  }

  TEST_CASE("discretisation: integrated noise over 1 s is independent of the sample period") {
    // Over T seconds, the integral of the accelerometer's white noise (a velocity error) has
    // variance sigma_c^2 T and the bias walk has variance sigma_b^2 T, whatever dt is. Checked
    // by Monte-Carlo with a chi-square(runs*3) interval (99.9 %).
    noise_densities<double> d;  // EuRoC datasheet values
    const int runs = 400;
    for (double dt : {0.0025, 0.005, 0.02}) {
      noise_generator<double> gen(d, 99);
      double sum_v = 0, sum_b = 0;
      const int steps = static_cast<int>(std::lround(1.0 / dt));
      for (int r = 0; r < runs; ++r) {
        gen.set_biases(Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero());
        Eigen::Vector3d v = Eigen::Vector3d::Zero(), a, w, b_prev = Eigen::Vector3d::Zero();
        for (int k = 0; k < steps; ++k) {
          gen.corrupt(dt, Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero(), a, w);
          v += (a - gen.accel_bias()) * dt;  // the white part only
          b_prev = gen.accel_bias();
        }
        sum_v += v.squaredNorm() / d.velocity_variance(1.0);
        sum_b += b_prev.squaredNorm() / d.accel_bias_variance(1.0);
      }
      const double n = runs * 3.0;
      const double lo = filter::chi_square_quantile(0.0005, n),
                   hi = filter::chi_square_quantile(0.9995, n);
      CHECK(sum_v > lo);
      CHECK(sum_v < hi);
      CHECK(sum_b > lo);
      CHECK(sum_b < hi);
    }
    const auto n5 = d.discretise(0.005);
    CHECK(n5.accel_sigma == doctest::Approx(2.0e-3 / std::sqrt(0.005)));
    CHECK(n5.gyro_bias_sigma == doctest::Approx(1.9393e-5 * std::sqrt(0.005)));
    CHECK(d.scaled(4.0, 2.0).gyro_noise_density == doctest::Approx(4 * 1.6968e-4));
  }

  TEST_CASE("the noise generator allocates nothing per sample") {
    noise_generator<float> gen(noise_densities<double>{}.cast<float>(), 1);
    Eigen::Vector3f a, w;
    quadnav_test::alloc_counter allocs;
    for (int k = 0; k < 1000; ++k)
      gen.corrupt(0.005f, Eigen::Vector3f::Zero(), Eigen::Vector3f::Zero(), a, w);
    CHECK(allocs.count() == 0);
  }
}

TEST_SUITE("imu/euroc_reader") {
  TEST_CASE("exact timestamps: scientific notation, decimals and plain integers") {
    std::int64_t t = 0;
    const char* a = "1.40363657975856E+018";
    REQUIRE(imu::detail::parse_exact_ns(a, a + std::strlen(a), t));
    CHECK(t == 1403636579758560000LL);
    const char* b = "1403715523912140000";
    REQUIRE(imu::detail::parse_exact_ns(b, b + std::strlen(b), t));
    CHECK(t == 1403715523912140000LL);
    const char* c = " 1403636763.853 ";
    REQUIRE(imu::detail::parse_exact_ns(c, c + std::strlen(c), t));
    CHECK(t == 1403636764LL);  // a decimal number of ns, rounded to nearest
    const char* zero = "0";    // a simulated sequence starts at t = 0
    REQUIRE(imu::detail::parse_exact_ns(zero, zero + 1, t));
    CHECK(t == 0);
    for (const char* bad : {"", "abc", "-5", "-0.5", "1e", "1.2.3", "9.9e+30", "12x"})
      CHECK_FALSE(imu::detail::parse_exact_ns(bad, bad + std::strlen(bad), t));
  }

  TEST_CASE(
      "the shipped cut of the dirty MH_01 file: 400 samples accepted, the 7-line tail reported") {
    const std::string path = quadnav_test::test_data("fusion/mh01_imu0_dirty_cut.csv");
    std::vector<imu_sample<double>> s;
    std::vector<csv_issue> issues;
    REQUIRE(read_euroc_imu_csv(path.c_str(), s, &issues).ok());
    CHECK(s.size() == 400);
    REQUIRE(issues.size() == 7);
    for (std::size_t i = 0; i < 7; ++i) CHECK(issues[i].line == 402 + i);
    CHECK(s.front().t_ns == 1403636579758560000LL);
    CHECK(s[1].t_ns - s[0].t_ns == 5000000);
    CHECK(s.front().gyro.isApprox(Eigen::Vector3d(-0.0991347015, 0.1473057889, 0.0272271363)));
    CHECK(s.front().accel.isApprox(Eigen::Vector3d(8.1476917083, -0.3759215833, -2.40262925)));
  }

  TEST_CASE("the whole dirty MH_01 file from ../shared/data") {
    const std::string path = quadnav_test::shared_data("euroc/MH_01_easy/imu0.csv");
    QUADNAV_REQUIRE_DATA(path);
    std::vector<imu_sample<double>> s;
    std::vector<csv_issue> issues;
    REQUIRE(read_euroc_imu_csv(path.c_str(), s, &issues).ok());
    const std::size_t lines = count_lines(path);
    CHECK(s.size() == 36820);
    REQUIRE(issues.size() == 7);
    CHECK(issues.back().line == lines);
    CHECK(issues.front().line == lines - 6);
    for (std::size_t i = 1; i < s.size(); ++i) {
      const std::int64_t dt = s[i].t_ns - s[i - 1].t_ns;
      if (dt <= 0 || dt > 50000000) {
        FAIL("sample " << i << " has dt " << dt);
        break;
      }
    }
  }

  TEST_CASE("malformed lines are reported by number and skipped; state of `out` kept on failure") {
    const std::string text =
        "#timestamp [ns],w_x,w_y,w_z,a_x,a_y,a_z\r\n"
        "1000000000,0.1,0.2,0.3,1,2,9.8\r\n"  // 2: ok (CRLF)
        "1005000000,0.1,0.2,0.3,1,2\n"        // 3: 6 fields
        "1010000000,0.1,0.2,0.3,1,2,9.8,7\n"  // 4: 8 fields
        "1015000000,nan,0.2,0.3,1,2,9.8\n"    // 5: NaN
        "999000000,0.1,0.2,0.3,1,2,9.8\n"     // 6: goes back in time
        "1.0E+009,0.1,0.2,0.3,1,2,9.8\n"      // 7: duplicate of line 2
        "\n"                                  // 8: empty
        "1.02e9,0.1,0.2,0.3,1,2,9.8\n"        // 9: ok
        "1025000000, 0.1 ,0.2,0.3,1,2,9.8";   // 10: ok, spaces, no final newline
    const std::string path = write_temp("dirty.csv", text);
    std::vector<imu_sample<double>> s;
    std::vector<csv_issue> issues;
    REQUIRE(read_euroc_imu_csv(path.c_str(), s, &issues).ok());
    REQUIRE(s.size() == 3);
    CHECK(s[1].t_ns == 1020000000);
    CHECK(s[2].gyro(0) == 0.1);
    REQUIRE(issues.size() == 6);
    const std::size_t expected_lines[] = {3, 4, 5, 6, 7, 8};
    for (std::size_t i = 0; i < 6; ++i) CHECK(issues[i].line == expected_lines[i]);
    std::vector<imu_sample<double>> keep(2);
    CHECK(read_euroc_imu_csv("/nonexistent.csv", keep) == errc::io_error);
    CHECK(read_euroc_imu_csv(write_temp("none.csv", "#only a header\n,,,\n").c_str(), keep) ==
          errc::empty_input);
    CHECK(keep.size() == 2);
  }

  TEST_CASE("in memory: a NUL byte or an over-long line is reported, the next line still read") {
    // Through fgets a NUL byte made its line look over-long, and the line after it was skipped
    // as the over-long line's rest, silently.
    const char raw[] =
        "1000000000,0.1,0.2,0.3,1,2,9.8\n1005000000,0.1\0,0.2,0.3,1,2,9.8\n"
        "1010000000,0.1,0.2,0.3,1,2,9.8\n";
    std::vector<imu_sample<double>> s;
    std::vector<csv_issue> issues;
    REQUIRE(parse_euroc_imu_csv(std::string_view(raw, sizeof raw - 1), s, &issues).ok());
    REQUIRE(s.size() == 2);
    CHECK(s[1].t_ns == 1010000000);
    REQUIRE(issues.size() == 1);
    CHECK(issues[0].line == 2);
    CHECK(std::string(issues[0].reason) == "line holds a NUL byte");
    // 4095 characters is the longest line read (4096 and more are reported)
    const std::string row = "1015000000,0.1,0.2,0.3,1,2,9.8";
    std::string text = row + std::string(4095 - row.size(), ' ') + "\n" +
                       "1020000000,0.1,0.2,0.3,1,2,9.8" + std::string(4096 - row.size(), ' ') +
                       "\n";
    s.clear();
    issues.clear();
    REQUIRE(parse_euroc_imu_csv(text, s, &issues).ok());
    REQUIRE(s.size() == 1);
    REQUIRE(issues.size() == 1);
    CHECK(issues[0].line == 2);
    CHECK(std::string(issues[0].reason) == "line longer than 4095 characters");
  }
}
