// Trajectory readers and writers: round trips, real files, malformed files name file and line.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>
#include <unistd.h>

#include "quadnav/metrics/trajectory_io.hpp"
#include "test_support.hpp"

using namespace quadnav;
using namespace quadnav::metrics;

namespace {

std::string temp_path(const char* name) {
  return "/tmp/quadnav_test_trajio_" + std::to_string(static_cast<long>(::getpid())) + "_" + name;
}

void write_text(const std::string& path, const char* text) {
  std::FILE* f = std::fopen(path.c_str(), "wb");
  REQUIRE(f != nullptr);
  std::fputs(text, f);
  std::fclose(f);
}

trajectory make_trajectory(int n) {
  trajectory t;
  for (int i = 0; i < n; ++i) {
    stamped_pose s;
    const double a = 0.1 * i;
    s.t = 1403638158.195097 + 0.05 * i;
    s.p = Eigen::Vector3d(std::cos(a) * 1.7, std::sin(a) * -2.3, 0.01 * i + 1.0 / 3.0);
    s.q = Eigen::Quaterniond(Eigen::AngleAxisd(a, Eigen::Vector3d(0.2, -0.5, 1.0).normalized()));
    t.poses.push_back(s);
  }
  return t;
}

bool message_has(const status& s, const char* needle) {
  return std::strstr(s.message(), needle) != nullptr;
}

}  // namespace

TEST_SUITE("metrics/trajectory_io") {
  TEST_CASE("TUM round trip keeps every double") {
    const trajectory t = make_trajectory(50);
    const std::string path = temp_path("rt.tum");
    REQUIRE(write_tum(path, t).ok());
    auto back = read_tum(path);
    REQUIRE(back.has_value());
    REQUIRE(back->size() == t.size());
    for (std::size_t i = 0; i < t.size(); ++i) {
      CHECK(back->poses[i].t == t.poses[i].t);
      CHECK(back->poses[i].p == t.poses[i].p);
      // normalised on reading: equal up to the last bit of the norm
      CHECK(back->poses[i].q.angularDistance(t.poses[i].q) < 1e-15);
    }
    std::remove(path.c_str());
  }

  TEST_CASE("EuRoC csv round trip (8 and 17 columns) and ns time") {
    trajectory t = make_trajectory(20);
    const std::string path = temp_path("rt.csv");
    REQUIRE(write_euroc_csv(path, t).ok());
    auto back = read_euroc_csv(path);
    REQUIRE(back.has_value());
    REQUIRE(back->size() == 20);
    CHECK(back->extras.empty());
    for (std::size_t i = 0; i < t.size(); ++i) {
      CHECK(std::abs(back->poses[i].t - t.poses[i].t) < 1e-6);  // ns rounding at 1.4e9 s
      CHECK((back->poses[i].p - t.poses[i].p).norm() < 1e-15);
    }
    for (std::size_t i = 0; i < t.size(); ++i) {
      euroc_state_extra x;
      x.v = Eigen::Vector3d(0.1 * static_cast<double>(i), -0.2, 0.3);
      x.bw = Eigen::Vector3d(1e-3, 2e-3, -3e-3);
      x.ba = Eigen::Vector3d(0.05, -0.06, 0.07);
      t.extras.push_back(x);
    }
    REQUIRE(write_euroc_csv(path, t).ok());
    back = read_euroc_csv(path);
    REQUIRE(back.has_value());
    REQUIRE(back->extras.size() == 20);
    CHECK(back->extras[7].v == t.extras[7].v);
    CHECK(back->extras[7].ba == t.extras[7].ba);
    std::remove(path.c_str());
  }

  TEST_CASE("KITTI round trip, index time") {
    const trajectory t = make_trajectory(15);
    const std::string path = temp_path("rt.kitti");
    REQUIRE(write_kitti(path, t).ok());
    auto back = read_kitti(path);
    REQUIRE(back.has_value());
    REQUIRE(back->size() == 15);
    for (std::size_t i = 0; i < t.size(); ++i) {
      CHECK(back->poses[i].t == static_cast<double>(i));
      CHECK(back->poses[i].p == t.poses[i].p);
      CHECK(back->poses[i].q.angularDistance(t.poses[i].q) < 1e-14);
    }
    std::remove(path.c_str());
  }

  TEST_CASE("EuRoC ground truth with a header, shipped and real") {
    // The EuRoC header has text; scientific-notation ns also parses.
    const std::string path = temp_path("gt.csv");
    write_text(
        path,
        "#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], "
        "q_RS_y [], q_RS_z []\n"
        "1403715524922140000,0.515292,1.996597,0.971028,0.161869,0.790012,-0.205215,0.554587\n"
        "1.40371552494714E+018,0.51512,1.996234,0.970893,0.162049,0.789908,-0.20555,0.554559\n");
    auto t = read_euroc_csv(path);
    REQUIRE(t.has_value());
    REQUIRE(t->size() == 2);
    CHECK(t->poses[0].t == doctest::Approx(1403715524.92214).epsilon(1e-15));
    CHECK(t->poses[1].t - t->poses[0].t == doctest::Approx(0.025).epsilon(1e-6));
    // w x y z order
    CHECK(t->poses[0].q.w() == doctest::Approx(0.161869).epsilon(1e-5));
    CHECK(t->poses[0].q.x() == doctest::Approx(0.790012).epsilon(1e-5));
    std::remove(path.c_str());

    const std::string chunk = quadnav_test::shared_data("euroc/V1_02_medium_chunk/groundtruth.csv");
    QUADNAV_REQUIRE_DATA(chunk);
    auto real = read_euroc_csv(chunk);
    REQUIRE(real.has_value());
    CHECK(real->size() > 1000);
    CHECK(real->extras.size() == real->size());
  }

  TEST_CASE("the shipped rpg trajectories read") {
    auto gt = read_tum(
        quadnav_test::test_data("trajectories/rpg_vislam_rp_MH_04/stamped_groundtruth.txt"));
    REQUIRE(gt.has_value());
    CHECK(gt->size() == 19753);  // 19754 lines, one comment
    auto est = read_tum(
        quadnav_test::test_data("trajectories/rpg_vislam_rp_MH_04/stamped_traj_estimate0.txt"));
    REQUIRE(est.has_value());
    CHECK(est->size() == 1347);
    CHECK(est->poses[0].t == 1403638158.1950969696);
    CHECK(est->poses[0].p.x() == -1.2758069095688446826);
  }

  TEST_CASE("malformed files give an error naming the file and the line") {
    const std::string path = temp_path("bad.tum");
    const std::string name = path.substr(path.rfind('/') + 1);
    struct bad_case {
      const char* text;
      int line;
      errc code;
    };
    const bad_case cases[] = {
        {"# c\n1 0 0 0 0 0 0 1\n2 0 0 0 0 0 1\n", 3, errc::parse_error},    // 7 fields
        {"1 0 0 0 0 0 0 1\n2 0 0 x 0 0 0 1\n", 2, errc::parse_error},       // not a number
        {"1 0 0 0 0 0 0 1\n2 0 0 0 0 0 0 0\n", 2, errc::invalid_argument},  // zero quaternion
        {"1 0 0 0 0 0 0 1\n\n0.5 0 0 0 0 0 0 1\n", 3, errc::out_of_order},  // backwards
        {"1 0 0 nan 0 0 0 1\n", 1, errc::not_finite},                       // NaN
        {"1 0 0 0 0 0 0 1 9\n", 1, errc::parse_error},                      // 9 fields
        {"1 0 0 0 0 0 0 1junk\n", 1, errc::parse_error},                    // glued text
    };
    for (const auto& c : cases) {
      write_text(path, c.text);
      error_text err;
      auto r = read_tum(path, &err);
      REQUIRE_FALSE(r.has_value());
      CHECK(r.error().code() == c.code);
      const std::string where = name + ":" + std::to_string(c.line) + ":";
      INFO(r.error().message());
      CHECK(message_has(r.error(), where.c_str()));
      CHECK(std::strcmp(err.c_str(), r.error().message()) == 0);
    }
    write_text(path, "# only a comment\n\n");
    auto empty = read_tum(path);
    CHECK(empty.error().code() == errc::empty_input);
    CHECK(message_has(empty.error(), name.c_str()));

    write_text(path, "1,0,0,0,1,0,0,0\n2,0,0,0,1,0,0,0,1,2,3,4,5,6,7,8,9\n");
    auto mixed = read_euroc_csv(path);
    CHECK(mixed.error().code() == errc::parse_error);
    CHECK(message_has(mixed.error(), (name + ":2:").c_str()));

    write_text(path, "1 0 0 0 0 1 0 0 0 0 1 0\n2 0 0 0 0 2 0 0 0 0 1 0\n");
    auto notrot = read_kitti(path);
    CHECK(notrot.error().code() == errc::invalid_argument);
    CHECK(message_has(notrot.error(), (name + ":2:").c_str()));
    std::remove(path.c_str());

    // Found by fuzz_trajectory_tum / fuzz_trajectory_euroc (tests/fuzz/regressions): a
    // coefficient beyond ~1e154 overflowed the squared norm and normalised to a zero quaternion.
    auto big = parse_tum("1 0 0 0 0 0 0 1e200\n2 0 0 0 1e308 0 0 1e308\n", "big.txt");
    REQUIRE(big.has_value());
    CHECK(big->poses[0].q.isApprox(Eigen::Quaterniond::Identity()));
    CHECK(std::abs(big->poses[1].q.norm() - 1.0) < 1e-12);
    CHECK(std::abs(big->poses[1].q.x() - std::sqrt(0.5)) < 1e-12);
    auto big_euroc = parse_euroc_csv("1,0,0,0,0.55,0.14,-1e308,0.8\n");
    REQUIRE(big_euroc.has_value());
    CHECK(std::abs(big_euroc->poses[0].q.y() + 1.0) < 1e-12);
    // A NUL byte in a line is an error naming the line (the text after it was ignored).
    const char with_nul[] = "1 0 0 0 0 0 0 1\n2 0 0 0 0 0 0 1\0 junk\n";
    auto nul = parse_tum(std::string_view(with_nul, sizeof with_nul - 1), "nul.txt");
    REQUIRE_FALSE(nul.has_value());
    CHECK(message_has(nul.error(), "nul.txt:2: the line holds a NUL byte"));

    auto missing = read_tum("/nonexistent/dir/est.txt");
    CHECK(missing.error().code() == errc::io_error);
    CHECK(message_has(missing.error(), "/nonexistent/dir/est.txt"));
  }
}
