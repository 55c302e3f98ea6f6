// Calibration readers: the real EuRoC sensor.yaml and Kalibr camchain fixtures, the two files
// cross-checked against each other, the YAML subset, and malformed files (errors name the line).
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>

#include "quadnav/camera/calibration.hpp"
#include "quadnav/camera/detail/yaml_lite.hpp"
#include "test_support.hpp"

using namespace quadnav;
using namespace quadnav::camera;

namespace {

std::string euroc_mav0() { return quadnav_test::test_data("euroc/V1_01_easy_mini/mav0"); }

std::string write_temp(const std::string& name, const std::string& text) {
  const std::string path = "/tmp/quadnav_test_calib_" + name;
  std::ofstream(path) << text;
  return path;
}

// A well-formed Kalibr camchain (no %YAML header, T_cam_imu as Kalibr writes it, T_cn_cnm1)
// with an equidistant pair; edited below to make bad variants.
const char* k_kalibr_equi = R"(cam0:
  T_cam_imu:
  - [0.0, -1.0, 0.0, 0.01]
  - [1.0, 0.0, 0.0, -0.02]
  - [0.0, 0.0, 1.0, 0.03]
  - [0.0, 0.0, 0.0, 1.0]
  cam_overlaps: [1]
  camera_model: pinhole
  distortion_coeffs: [-0.0105, 0.0474, -0.0442, 0.0079]
  distortion_model: equidistant
  intrinsics: [285.7, 286.1, 418.3, 401.9]
  resolution: [848, 800]
  rostopic: /camera/fisheye1/image_raw
cam1:
  T_cam_imu:
  - [0.0, -1.0, 0.0, -0.054]
  - [1.0, 0.0, 0.0, -0.02]
  - [0.0, 0.0, 1.0, 0.03]
  - [0.0, 0.0, 0.0, 1.0]
  T_cn_cnm1:
  - [1.0, 0.0, 0.0, -0.064]
  - [0.0, 1.0, 0.0, 0.0]
  - [0.0, 0.0, 1.0, 0.0]
  - [0.0, 0.0, 0.0, 1.0]
  camera_model: pinhole
  distortion_coeffs: [-0.0110, 0.0480, -0.0450, 0.0081]
  distortion_model: equidistant
  intrinsics: [284.9, 285.3, 425.2, 398.4]
  resolution: [848, 800]
)";

}  // namespace

TEST_SUITE("camera/calibration") {
  TEST_CASE("EuRoC sensor.yaml: cam0 of V1_01") {
    std::string diag;
    auto c = read_euroc_sensor_yaml(euroc_mav0() + "/cam0/sensor.yaml", &diag);
    REQUIRE_MESSAGE(c.has_value(), diag);
    CHECK(c->model.kind == model_kind::pinhole_radtan);
    CHECK(c->width == 752);
    CHECK(c->height == 480);
    CHECK(c->rate_hz == 20.0);
    CHECK(c->model.params[0] == 458.654);
    CHECK(c->model.params[3] == 248.375);
    CHECK(c->model.params[4] == -0.28340811);
    CHECK(c->model.params[7] == 1.76187114e-05);
    const Eigen::Matrix3d R = c->body_T_cam.linear();
    CHECK((R.transpose() * R - Eigen::Matrix3d::Identity()).norm() < 1e-12);
    CHECK(R(0, 1) == doctest::Approx(-0.999880929698).epsilon(1e-9));
    CHECK(c->body_T_cam.translation().y() == doctest::Approx(-0.064676986768));
  }

  TEST_CASE("EuRoC stereo from two sensor.yaml files equals the Kalibr camchain") {
    auto s = read_euroc_stereo(euroc_mav0());
    REQUIRE(s.has_value());
    std::string diag;
    auto k = read_kalibr_camchain(
        quadnav_test::test_data("euroc/calibration/kalibr_imucam_chain.yaml"), &diag);
    REQUIRE_MESSAGE(k.has_value(), diag);
    CHECK(k->cam0.model.params == s->cam0.model.params);
    CHECK(k->cam1.model.params == s->cam1.model.params);
    CHECK(k->cam1.width == 752);
    double worst = 0.0;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c)
        worst = std::max(worst, std::abs(k->cam1_T_cam0(r, c) - s->cam1_T_cam0(r, c)));
    CHECK(worst < 1e-12);
    // The EuRoC stereo rig: about 11 cm baseline, cam1 to the right of cam0 (+x of cam0), and
    // nearly parallel optical axes.
    const Eigen::Isometry3d cam0_T_cam1 = s->cam1_T_cam0.inverse();
    CHECK(cam0_T_cam1.translation().norm() == doctest::Approx(0.110).epsilon(0.01));
    CHECK(cam0_T_cam1.translation().x() > 0.10);
    const double angle = Eigen::AngleAxisd(s->cam1_T_cam0.linear()).angle();
    CHECK(angle < 0.02);  // 0.82 degrees in the EuRoC calibration
  }

  TEST_CASE("Kalibr camchain with T_cam_imu, T_cn_cnm1 and the equidistant model") {
    const std::string path = write_temp("equi.yaml", k_kalibr_equi);
    std::string diag;
    auto k = read_kalibr_camchain(path, &diag);
    REQUIRE_MESSAGE(k.has_value(), diag);
    CHECK(k->cam0.model.kind == model_kind::equidistant);
    CHECK(k->cam1.model.params[2] == 425.2);
    CHECK(k->cam0.width == 848);
    CHECK(k->cam1_T_cam0.translation().x() == doctest::Approx(-0.064));
    // body_T_cam is the inverse of T_cam_imu.
    CHECK(k->cam0.body_T_cam.translation().isApprox(Eigen::Vector3d(0.02, 0.01, -0.03)));
    std::remove(path.c_str());
  }

  TEST_CASE("YAML subset: nesting, flow sequences over lines, comments, quotes") {
    camera::detail::yaml_parser p;
    camera::detail::yaml_node root;
    camera::detail::yaml_error err;
    const std::string text =
        "%YAML:1.0\n---\n# comment\na: 1  # trailing\nb:\n  c: 'x # not a comment'\n"
        "  d: [1, [2, 3],\n       4]\ne:\n- 5\n- [6, 7]\nf: !!opencv-matrix\n  rows: 1\n";
    REQUIRE(p.parse(text, root, err).ok());
    REQUIRE(root.find("a") != nullptr);
    CHECK(root.find("a")->value == "1");
    CHECK(root.find("a")->line == 4);
    const auto* b = root.find("b");
    REQUIRE(b != nullptr);
    CHECK(b->find("c")->value == "x # not a comment");
    const auto* d = b->find("d");
    REQUIRE(d->is_sequence());
    REQUIRE(d->items.size() == 3);
    CHECK(d->items[1].items[1].value == "3");
    CHECK(d->items[2].value == "4");
    const auto* e = root.find("e");
    REQUIRE(e->is_sequence());
    CHECK(e->items.size() == 2);
    CHECK(e->items[1].items[0].value == "6");
    CHECK(root.find("f")->find("rows")->value == "1");
  }

  TEST_CASE("YAML subset: nesting deeper than 64 levels is an error, not a stack overflow") {
    // tests/fuzz/regressions/yaml_lite/flow_nested_10000_levels_stack_overflow.yaml: the
    // recursive descent exhausted the stack (AddressSanitizer: stack-overflow).
    camera::detail::yaml_parser p;
    camera::detail::yaml_node root;
    camera::detail::yaml_error err;
    const int n = camera::detail::yaml_parser::k_max_depth;
    auto flow = [](int depth) {
      return "a: " + std::string(static_cast<std::size_t>(depth), '[') +
             std::string(static_cast<std::size_t>(depth), ']') + "\n";
    };
    CHECK(p.parse(flow(n), root, err).ok());
    CHECK_FALSE(p.parse(flow(n + 1), root, err).ok());
    CHECK(err.line == 1);
    CHECK(err.message.find("nested deeper than 64") != std::string::npos);
    CHECK_FALSE(p.parse(flow(100000), root, err).ok());
    std::string blocks;
    for (int i = 0; i <= n; ++i) blocks += std::string(static_cast<std::size_t>(i), ' ') + "a:\n";
    CHECK_FALSE(p.parse(blocks, root, err).ok());
    CHECK(err.line == n + 1);
    CHECK(err.message.find("nested deeper than 64") != std::string::npos);
    std::string diag;
    auto cam = parse_euroc_sensor_yaml(flow(100000), "deep.yaml", &diag);
    CHECK(cam.error() == errc::parse_error);
    CHECK(diag.find("deep.yaml:1: flow sequences nested deeper than 64 levels") == 0);
  }

  TEST_CASE("malformed files give a status and a file:line diagnostic") {
    struct bad_case {
      const char* name;
      std::string text;
      int line;  // expected line in the diagnostic (0: no line)
      const char* what;
    };
    std::string good = k_kalibr_equi;
    auto replace = [&](const std::string& from, const std::string& to) {
      std::string s = good;
      const auto pos = s.find(from);
      REQUIRE(pos != std::string::npos);
      s.replace(pos, from.size(), to);
      return s;
    };
    const bad_case cases[] = {
        {"unclosed", replace("[285.7, 286.1, 418.3, 401.9]", "[285.7, 286.1, 418.3, 401.9"), 0,
         "never closed"},
        {"short", replace("[285.7, 286.1, 418.3, 401.9]", "[285.7, 286.1, 418.3]"), 11,
         "needs 4 numbers"},
        {"nan", replace("[285.7, 286.1, 418.3, 401.9]", "[285.7, nan, 418.3, 401.9]"), 11,
         "not a finite number"},
        {"text", replace("[285.7, 286.1, 418.3, 401.9]", "[285.7, 28x6.1, 418.3, 401.9]"), 11,
         "not a finite number"},
        {"model", replace("distortion_model: equidistant", "distortion_model: fov"), 10,
         "not supported"},
        {"rotation", replace("- [0.0, -1.0, 0.0, 0.01]", "- [0.0, -1.5, 0.0, 0.01]"), 3,
         "not a rigid transform"},
        {"rowcount", replace("  - [0.0, 0.0, 0.0, 1.0]\n  cam_overlaps", "  cam_overlaps"), 3,
         "4 rows"},
        {"indent",
         replace("  camera_model: pinhole\n  distortion_coeffs: [-0.0105",
                 "  camera_model: pinhole\n     distortion_coeffs: [-0.0105"),
         9, "indentation"},
        {"missing", replace("  resolution: [848, 800]\n  rostopic", "  rostopic"), 2,
         "missing key 'resolution'"},
        {"nocam1", good.substr(0, good.find("cam1:")), 0, "missing key 'cam1'"},
        {"focal", replace("[285.7, 286.1, 418.3, 401.9]", "[-285.7, 286.1, 418.3, 401.9]"), 11,
         "focal"},
    };
    for (const auto& c : cases) {
      const std::string name = c.name;
      CAPTURE(name);
      const std::string path = write_temp(std::string(c.name) + ".yaml", c.text);
      std::string diag;
      auto k = read_kalibr_camchain(path, &diag);
      CHECK_FALSE(k.has_value());
      CHECK(diag.find(path) == 0);
      CHECK(diag.find(c.what) != std::string::npos);
      if (c.line > 0) CHECK(diag.find(path + ":" + std::to_string(c.line) + ":") == 0);
      std::remove(path.c_str());
    }
    std::string diag;
    CHECK(read_kalibr_camchain("/nonexistent/camchain.yaml", &diag).error() == errc::io_error);
    CHECK(diag.find("/nonexistent/camchain.yaml") == 0);
    const std::string empty = write_temp("empty.yaml", "");
    CHECK(read_euroc_sensor_yaml(empty).error() == errc::empty_input);
    const std::string imu = write_temp("imu.yaml", "sensor_type: imu\nrate_hz: 200\n");
    CHECK(read_euroc_sensor_yaml(imu, &diag).error() == errc::unsupported_format);
    CHECK(diag == imu + ":1: sensor_type is 'imu', not 'camera'");
    std::remove(empty.c_str());
    std::remove(imu.c_str());
  }
}
