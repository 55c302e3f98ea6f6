// quadnav-test: imgcodecs
// The input side of `quadnav replay` (examples/desktop/replay_input.hpp) on folders converted by
// other tools: 16-bit PNGs (12-bit content stays bright, the depth is held
// per sequence), RGB PNGs (luminance), undecodable files; ground truth from
// state_groundtruth_estimate0, mocap0 / vicon0 (with their sensor.yaml T_BS) or leica0
// (position only), with or without a header, and malformed ground truth named by file and line.
// Fixtures are written by the test into /tmp.
#include <doctest/doctest.h>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <string>
#include <sys/stat.h>
#include <unistd.h>

#include "../../examples/desktop/replay_input.hpp"
#include "test_support.hpp"

namespace {

std::string temp_root() {
  static const std::string root = [] {
    std::string r = "/tmp/quadnav_test_replay_input_" + std::to_string(::getpid());
    ::mkdir(r.c_str(), 0755);
    return r;
  }();
  return root;
}

void write(const std::string& path, const std::string& text) {
  std::ofstream(path, std::ios::binary) << text;
}

void mkdirs(const std::string& p) {
  for (std::size_t i = 1; i <= p.size(); ++i)
    if (i == p.size() || p[i] == '/') ::mkdir(p.substr(0, i).c_str(), 0755);
}

const char* k_tbs_yaml =
    "%YAML:1.0\nsensor_type: position\ncomment: a tracker\nT_BS:\n  cols: 4\n  rows: 4\n"
    "  data: [1.0, 0.0, 0.0, 0.07,\n         0.0, 1.0, 0.0, -0.02,\n         0.0, 0.0, 1.0, -0.1,\n"
    "         0.0, 0.0, 0.0, 1.0]\n";

}  // namespace

TEST_SUITE("vo/replay_input") {
  TEST_CASE("16-bit PNGs: scaled by the bit depth the sequence uses; RGB by luminance") {
    // a 12-bit camera stored in 16 bits: a ramp up to 4095
    cv::Mat a(37, 51, CV_16UC1);
    for (int y = 0; y < a.rows; ++y)
      for (int x = 0; x < a.cols; ++x)
        a.at<std::uint16_t>(y, x) = static_cast<std::uint16_t>((x * 80 + y * 3) % 4096);
    a.at<std::uint16_t>(0, 0) = 4095;
    const std::string pa = temp_root() + "/a16.png", pb = temp_root() + "/b16.png";
    REQUIRE(cv::imwrite(pa, a));
    quadnav_cli::depth_state ds;
    cv::Mat g;
    std::string why;
    REQUIRE(quadnav_cli::load_gray8(pa, g, ds, why));
    CHECK(ds.bits == 12);
    REQUIRE(g.type() == CV_8UC1);
    REQUIRE(g.size() == a.size());
    int worst = 0;
    for (int y = 0; y < a.rows; ++y)
      for (int x = 0; x < a.cols; ++x)
        worst = std::max(worst, std::abs(static_cast<int>(g.at<std::uint8_t>(y, x)) -
                                         static_cast<int>(a.at<std::uint16_t>(y, x)) / 16));
    CHECK(worst <= 1);  // rounding of convertTo
    CHECK(static_cast<int>(g.at<std::uint8_t>(0, 0)) == 255);
    // a darker later frame keeps the depth (no brightness jump); a brighter one raises it
    cv::Mat dark = a / 4;
    REQUIRE(cv::imwrite(pb, dark));
    REQUIRE(quadnav_cli::load_gray8(pb, g, ds, why));
    CHECK(ds.bits == 12);
    CHECK(static_cast<int>(g.at<std::uint8_t>(0, 0)) == 64);
    cv::Mat full = a * 16;
    REQUIRE(cv::imwrite(pb, full));
    REQUIRE(quadnav_cli::load_gray8(pb, g, ds, why));
    CHECK(ds.bits == 16);
    CHECK(static_cast<int>(g.at<std::uint8_t>(0, 0)) == 255);

    // RGB: grey pixels keep their value, colours map to the luminance (BT.601 weights)
    cv::Mat c(8, 9, CV_8UC3, cv::Scalar(90, 90, 90));
    c.at<cv::Vec3b>(2, 3) = cv::Vec3b(10, 200, 40);  // B, G, R
    const std::string pc = temp_root() + "/rgb.png";
    REQUIRE(cv::imwrite(pc, c));
    quadnav_cli::depth_state ds8;
    REQUIRE(quadnav_cli::load_gray8(pc, g, ds8, why));
    REQUIRE(g.type() == CV_8UC1);
    CHECK(static_cast<int>(g.at<std::uint8_t>(0, 0)) == 90);
    const double lum = 0.299 * 40 + 0.587 * 200 + 0.114 * 10;
    CHECK(std::abs(static_cast<double>(g.at<std::uint8_t>(2, 3)) - lum) <= 1.0);
    CHECK(ds8.bits == 0);

    // not an image
    const std::string pbad = temp_root() + "/not_an_image.png";
    write(pbad, "this is not a PNG");
    CHECK_FALSE(quadnav_cli::load_gray8(pbad, g, ds8, why));
    CHECK(why.find(pbad) == 0);
  }

  TEST_CASE(
      "ground truth: state estimate first, then mocap0 / vicon0 with T_BS, leica0 position only") {
    const std::string f = temp_root() + "/gt";
    quadnav_cli::ground_truth gt;
    std::string err;
    // none at all: fine, no file
    mkdirs(f + "/none/mav0");
    REQUIRE(quadnav_cli::read_any_ground_truth(f + "/none", gt, err));
    CHECK(gt.file.empty());

    // vicon0: 8 columns, a header without '#', CRLF, its sensor.yaml T_BS
    mkdirs(f + "/vicon/mav0/vicon0");
    write(f + "/vicon/mav0/vicon0/data.csv",
          "timestamp,p_x,p_y,p_z,q_w,q_x,q_y,q_z\r\n1000000000,1,2,3,1,0,0,0\r\n"
          "1050000000,1.1,2,3,0.7071068,0,0,0.7071068\r\n");
    write(f + "/vicon/mav0/vicon0/sensor.yaml", k_tbs_yaml);
    REQUIRE_MESSAGE(quadnav_cli::read_any_ground_truth(f + "/vicon", gt, err), err);
    CHECK(gt.file == f + "/vicon/mav0/vicon0/data.csv");
    CHECK_FALSE(gt.position_only);
    REQUIRE(gt.traj.poses.size() == 2);
    CHECK(gt.traj.poses[1].t == doctest::Approx(1.05));
    CHECK(gt.traj.poses[1].p.x() == doctest::Approx(1.1));
    CHECK(std::abs(gt.traj.poses[1].q.z()) == doctest::Approx(std::sqrt(0.5)).epsilon(1e-6));
    CHECK(gt.body_T_sensor.translation().x() == doctest::Approx(0.07));
    CHECK(gt.body_T_sensor.translation().z() == doctest::Approx(-0.1));

    // leica0: position only; a state estimate beside it wins
    mkdirs(f + "/leica/mav0/leica0");
    write(f + "/leica/mav0/leica0/data.csv",
          "#timestamp [ns],p_x,p_y,p_z\n100,0.5,0.25,1\n200,0.6,0.25,1\n300,0.7,0.25,1\n");
    REQUIRE_MESSAGE(quadnav_cli::read_any_ground_truth(f + "/leica", gt, err), err);
    CHECK(gt.position_only);
    CHECK(gt.traj.poses.size() == 3);
    CHECK(gt.traj.poses[2].p.x() == doctest::Approx(0.7));
    CHECK(gt.body_T_sensor.translation().norm() == 0.0);  // no sensor.yaml: identity
    mkdirs(f + "/leica/mav0/state_groundtruth_estimate0");
    std::string state = "#state\n";
    for (int i = 0; i < 3; ++i)
      state += std::to_string(100 + 100 * i) + ",1,2,3,1,0,0,0,0,0,0,0,0,0,0,0,0\n";
    write(f + "/leica/mav0/state_groundtruth_estimate0/data.csv", state);
    REQUIRE(quadnav_cli::read_any_ground_truth(f + "/leica", gt, err));
    CHECK(gt.file.find("state_groundtruth_estimate0") != std::string::npos);
    CHECK_FALSE(gt.position_only);

    // mocap0 (8 columns)
    mkdirs(f + "/mocap/mav0/mocap0");
    write(f + "/mocap/mav0/mocap0/data.csv", "1000,0,0,0,1,0,0,0\n2000,0,0,1,1,0,0,0\n");
    REQUIRE(quadnav_cli::read_any_ground_truth(f + "/mocap", gt, err));
    CHECK(gt.file.find("mocap0") != std::string::npos);
    CHECK(gt.traj.poses.size() == 2);
  }

  TEST_CASE("malformed ground truth: an error naming the file and line") {
    const std::string f = temp_root() + "/gtbad";
    struct bad_case {
      const char* name;
      const char* text;
      int line;
      const char* what;
    };
    const bad_case cases[] = {
        {"text", "#h\n100,1,2,3\n200,1,x,3\n", 3, "not a number"},
        {"width", "100,1,2,3,1,0,0,0\n200,1,2,3\n", 2, "earlier rows 8"},
        {"five", "100,1,2,3,4\n", 1, "5 fields"},
        {"order", "200,1,2,3\n100,1,2,3\n", 2, "do not increase"},
        {"quat", "100,1,2,3,0,0,0,0\n", 1, "not a rotation"},
        // tests/fuzz/regressions/replay_ground_truth: a norm of 1e189 passed 'norm > 0.5' and
        // normalised to a zero quaternion
        {"quat_long", "100,1,2,3,0.09678e+189,0.81,-0.11,0.56\n", 1, "not a rotation"},
        {"empty", "#only a header\n", 0, "no ground-truth rows"},
    };
    for (const auto& c : cases) {
      const std::string name = c.name;
      CAPTURE(name);
      const std::string dir = f + "/" + c.name + "/mav0/mocap0";
      mkdirs(dir);
      write(dir + "/data.csv", c.text);
      quadnav_cli::ground_truth gt;
      std::string err;
      CHECK_FALSE(quadnav_cli::read_any_ground_truth(f + "/" + c.name, gt, err));
      CAPTURE(err);
      const std::string where =
          dir + "/data.csv" + (c.line > 0 ? ":" + std::to_string(c.line) + ":" : std::string(":"));
      CHECK(err.find(where) == 0);
      CHECK(err.find(c.what) != std::string::npos);
    }
    // a bad T_BS in the tracker's sensor.yaml is named too
    const std::string dir = f + "/badyaml/mav0/vicon0";
    mkdirs(dir);
    write(dir + "/data.csv", "100,1,2,3,1,0,0,0\n");
    write(dir + "/sensor.yaml", "T_BS:\n  data: [1, 0, 0]\n");
    quadnav_cli::ground_truth gt;
    std::string err;
    CHECK_FALSE(quadnav_cli::read_any_ground_truth(f + "/badyaml", gt, err));
    CHECK(err.find(dir + "/sensor.yaml:2:") == 0);
  }
}
