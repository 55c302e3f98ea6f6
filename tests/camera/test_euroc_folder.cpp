// EuRoC-format folders written by other tools: data.csv variants (header or
// not, CRLF, spaces, whitespace separators, seconds, missing file names), cameras with different
// row counts and absent files (matched by timestamp, everything left out counted), malformed rows
// (file:line), and sensor.yaml variants (T_BS forms, comments, no distortion, equidistant, k3).
// The folders are written by the test into /tmp.
#include <doctest/doctest.h>

#include <cstdio>
#include <fstream>
#include <string>
#include <sys/stat.h>
#include <unistd.h>

#include "quadnav/camera/calibration.hpp"
#include "quadnav/camera/euroc_folder.hpp"
#include "test_support.hpp"

using namespace quadnav;
using namespace quadnav::camera;

namespace {

std::string temp_root() {
  static const std::string root = [] {
    std::string r = "/tmp/quadnav_test_euroc_folder_" + std::to_string(::getpid());
    ::mkdir(r.c_str(), 0755);
    return r;
  }();
  return root;
}

void write(const std::string& path, const std::string& text) {
  std::ofstream(path, std::ios::binary) << text;
}

/// A mav0 folder with the two data.csv texts; `files0`/`files1` name the image files created
/// (empty files: the listing only checks their existence).
std::string make_folder(const std::string& name, const std::string& csv0, const std::string& csv1,
                        const std::vector<std::string>& files0,
                        const std::vector<std::string>& files1) {
  const std::string mav0 = temp_root() + "/" + name + "/mav0";
  ::mkdir((temp_root() + "/" + name).c_str(), 0755);
  ::mkdir(mav0.c_str(), 0755);
  for (const char* cam : {"cam0", "cam1"}) {
    ::mkdir((mav0 + "/" + cam).c_str(), 0755);
    ::mkdir((mav0 + "/" + cam + "/data").c_str(), 0755);
  }
  write(mav0 + "/cam0/data.csv", csv0);
  write(mav0 + "/cam1/data.csv", csv1);
  for (const auto& f : files0) write(mav0 + "/cam0/data/" + f, "");
  for (const auto& f : files1) write(mav0 + "/cam1/data/" + f, "");
  return mav0;
}

const char* k_sensor_head = "%YAML:1.0\nsensor_type: camera\n";

std::string sensor_yaml(const std::string& tbs, const std::string& rest) {
  return std::string(k_sensor_head) + tbs + rest;
}

const std::string k_tbs_flat =
    "T_BS:\n  cols: 4\n  rows: 4\n  data: [1.0, 0.0, 0.0, 0.05, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, "
    "0.0, 0.0, 0.0, 0.0, 1.0]\n";
const std::string k_intr =
    "rate_hz: 10\nresolution: [1241, 376]\ncamera_model: pinhole\n"
    "intrinsics: [718.856, 718.856, 607.1928, 185.2157]\n";

}  // namespace

TEST_SUITE("camera/euroc_folder") {
  TEST_CASE("data.csv variants: header or not, CRLF, spaces, separators, seconds, no file name") {
    const std::string a = "#timestamp [ns],filename\n100,100.png\n200,200.png\n300,300.png\n";
    const std::string b =  // another tool: a plain header, CRLF, spaces, a blank line
        "timestamp, filename\r\n 100 , 100.png \r\n\r\n200,200.png\r\n300 ,300.png\r\n";
    const std::vector<std::string> f = {"100.png", "200.png", "300.png"};
    euroc_pair_report rep;
    std::string diag;
    auto p = list_euroc_stereo_pairs(make_folder("variants", a, b, f, f), &rep, &diag);
    REQUIRE_MESSAGE(p.has_value(), diag);
    REQUIRE(p->size() == 3);
    CHECK((*p)[0].timestamp_ns == 100);
    CHECK((*p)[2].timestamp_ns == 300);
    CHECK((*p)[1].right.substr((*p)[1].right.size() - 18) == "/cam1/data/200.png");
    CHECK(rep.cam0_rows == 3);
    CHECK(rep.cam1_rows == 3);
    CHECK(rep.left_out() == 0);

    // whitespace separator, seconds with a '.', a row without a file name (<stamp>.png), and
    // file names that are not the stamp (e.g. frame numbers)
    const std::string c = "0.0000001 000100.png\n0.0000002\t000200.png\n300\n";
    const std::string d = "100,left_0001.png\n200,left_0002.png\n300,left_0003.png\n";
    p = list_euroc_stereo_pairs(
        make_folder("seconds", c, d, {"000100.png", "000200.png", "300.png"},
                    {"left_0001.png", "left_0002.png", "left_0003.png"}),
        &rep, &diag);
    REQUIRE_MESSAGE(p.has_value(), diag);
    REQUIRE(p->size() == 3);
    CHECK((*p)[0].timestamp_ns == 100);
    CHECK((*p)[0].left.substr((*p)[0].left.size() - 10) == "000100.png");
    CHECK((*p)[2].left.substr((*p)[2].left.size() - 7) == "300.png");
    CHECK((*p)[1].right.substr((*p)[1].right.size() - 13) == "left_0002.png");
  }

  TEST_CASE("different row counts and absent files: matched by timestamp, the rest counted") {
    std::string c0 = "#t,f\n", c1 = "#t,f\n";
    std::vector<std::string> f0, f1;
    for (int i = 1; i <= 10; ++i) {
      const std::string s = std::to_string(i * 50);
      if (i != 3) c0 += s + "," + s + ".png\n";            // cam0 lacks row 3
      if (i != 7 && i != 8) c1 += s + "," + s + ".png\n";  // cam1 lacks rows 7, 8
      if (i != 5) f0.push_back(s + ".png");                // cam0 lists 5 but the file is absent
      f1.push_back(s + ".png");
    }
    c1 += "550,550.png\n";  // an extra cam1 row (cam0 ends at 500)
    f1.push_back("550.png");
    c0 += "200,200.png\n";  // a duplicate
    euroc_pair_report rep;
    std::string diag;
    auto p = list_euroc_stereo_pairs(make_folder("counts", c0, c1, f0, f1), &rep, &diag);
    REQUIRE(p.has_value());
    // common stamps: 1, 2, 4, 5, 6, 9, 10 (x50); 5 has no cam0 file
    CHECK(p->size() == 6);
    CHECK(rep.pairs == 6);
    CHECK(rep.cam0_rows == 10);
    CHECK(rep.cam1_rows == 9);
    CHECK(rep.only_cam0 == 2);  // 7, 8
    CHECK(rep.only_cam1 == 2);  // 3, 11
    CHECK(rep.missing_files == 1);
    CHECK(rep.duplicates == 1);
    CHECK(rep.first_missing.find("/cam0/data/250.png") != std::string::npos);
    for (std::size_t i = 1; i < p->size(); ++i)
      CHECK((*p)[i].timestamp_ns > (*p)[i - 1].timestamp_ns);
  }

  TEST_CASE("the real EuRoC micro cut: 4 absent cam1 files, counted") {
    const std::string mav0 = quadnav_test::shared_data("euroc/V1_01_easy_micro/mav0");
    QUADNAV_REQUIRE_DATA(mav0 + "/cam0/data.csv");
    euroc_pair_report rep;
    auto p = list_euroc_stereo_pairs(mav0, &rep);
    REQUIRE(p.has_value());
    CHECK(rep.pairs == p->size());
    CHECK(rep.pairs + rep.left_out() == std::max(rep.cam0_rows, rep.cam1_rows));
    CHECK(rep.left_out() >= 1);
  }

  TEST_CASE("malformed rows and folders: a status and a file:line diagnostic") {
    struct bad_case {
      const char* name;
      std::string csv0;
      const char* what;
      int line;
    };
    const bad_case cases[] = {
        {"text", "#h\n100,100.png\n1x00,1x00.png\n", "timestamp '1x00'", 3},
        {"negative", "100,100.png\n-5,-5.png\n", "timestamp '-5'", 2},
        {"nofield", "100,100.png\n,200.png\n", "timestamp ''", 2},
        {"two_headers", "timestamp,filename\nstamp,file\n", "timestamp 'stamp'", 2},
        // beyond int64 ns: was read as INT64_MAX (strtoll's saturation) and accepted
        {"overflow", "100,100.png\n99999999999999999999,a.png\n",
         "timestamp '99999999999999999999'", 2},
    };
    for (const auto& c : cases) {
      const std::string name = c.name;
      CAPTURE(name);
      const std::string mav0 = make_folder(std::string("bad_") + c.name, c.csv0, "100,100.png\n",
                                           {"100.png"}, {"100.png"});
      std::string diag;
      auto p = list_euroc_stereo_pairs(mav0, nullptr, &diag);
      REQUIRE_FALSE(p.has_value());
      CHECK(p.error() == errc::parse_error);
      CHECK(diag.find(mav0 + "/cam0/data.csv:" + std::to_string(c.line) + ":") == 0);
      CHECK(diag.find(c.what) != std::string::npos);
    }
    // no common timestamp: empty_input, and the diagnostic says what was found
    std::string diag;
    auto p = list_euroc_stereo_pairs(
        make_folder("disjoint", "100,100.png\n", "101,101.png\n", {"100.png"}, {"101.png"}),
        nullptr, &diag);
    REQUIRE_FALSE(p.has_value());
    CHECK(p.error() == errc::empty_input);
    CHECK(diag.find("0 common timestamps") != std::string::npos);
    // every listed file absent
    p = list_euroc_stereo_pairs(make_folder("nofiles", "100,100.png\n", "100,100.png\n", {}, {}),
                                nullptr, &diag);
    REQUIRE_FALSE(p.has_value());
    CHECK(diag.find("1 with an absent file, e.g. ") != std::string::npos);
    // no data.csv at all
    p = list_euroc_stereo_pairs(temp_root() + "/no_such_folder/mav0", nullptr, &diag);
    REQUIRE_FALSE(p.has_value());
    CHECK(p.error() == errc::io_error);
    CHECK(diag.find("no_such_folder/mav0/cam0/data.csv") != std::string::npos);
  }

  TEST_CASE("sensor.yaml variants: T_BS forms, comments, distortion absent / zero / equidistant") {
    const std::string tbs_lines =  // one row per line, comments, no rows/cols
        "T_BS:  # the camera in the body\n  data: [1.0, 0.0, 0.0, 0.05,   # row 0\n"
        "         0.0, 1.0, 0.0, 0.0,\n         0.0, 0.0, 1.0, 0.0,\n         0.0, 0.0, 0.0, "
        "1.0]\n";
    const std::string tbs_rows =  // Kalibr-style rows
        "T_BS:\n- [1.0, 0.0, 0.0, 0.05]\n- [0.0, 1.0, 0.0, 0.0]\n- [0.0, 0.0, 1.0, 0.0]\n"
        "- [0.0, 0.0, 0.0, 1.0]\n";
    struct good_case {
      const char* name;
      std::string text;
      model_kind kind;
      double k1;
    };
    const good_case cases[] = {
        {"flat_radtan",
         sensor_yaml(k_tbs_flat, k_intr +
                                     "distortion_model: radial-tangential\n"
                                     "distortion_coefficients: [-0.28, 0.07, 0.0002, 1.7e-05]\n"),
         model_kind::pinhole_radtan, -0.28},
        {"lines_zero",
         sensor_yaml(tbs_lines, k_intr + "distortion_model: radial-tangential\n"
                                         "distortion_coefficients: [0.0, 0.0, 0.0, 0.0]\n"),
         model_kind::pinhole_radtan, 0.0},
        {"rows_absent", sensor_yaml(tbs_rows, k_intr), model_kind::pinhole_radtan, 0.0},
        {"none", sensor_yaml(k_tbs_flat, k_intr + "distortion_model: none\n"),
         model_kind::pinhole_radtan, 0.0},
        {"empty_coeffs",
         sensor_yaml(k_tbs_flat, k_intr + "distortion_model: radial-tangential\n"
                                          "distortion_coefficients: []\n"),
         model_kind::pinhole_radtan, 0.0},
        {"k3_zero",
         sensor_yaml(k_tbs_flat, k_intr + "distortion_model: radtan\n"
                                          "distortion_coefficients: [0.1, 0.0, 0.0, 0.0, 0.0]\n"),
         model_kind::pinhole_radtan, 0.1},
        {"equidistant",
         sensor_yaml(k_tbs_flat, k_intr + "distortion_model: equidistant\n"
                                          "distortion_coefficients: [0.01, -0.02, 0.003, 0.0]\n"),
         model_kind::equidistant, 0.01},
    };
    for (const auto& c : cases) {
      const std::string name = c.name;
      CAPTURE(name);
      const std::string path = temp_root() + "/" + name + ".yaml";
      write(path, c.text);
      std::string diag;
      auto cam = read_euroc_sensor_yaml(path, &diag);
      REQUIRE_MESSAGE(cam.has_value(), diag);
      CHECK(cam->width == 1241);
      CHECK(cam->height == 376);
      CHECK(cam->rate_hz == doctest::Approx(10.0));
      CHECK(cam->model.kind == c.kind);
      CHECK(cam->model.params[0] == doctest::Approx(718.856));
      CHECK(cam->model.params[4] == doctest::Approx(c.k1));
      CHECK(cam->body_T_cam.translation().x() == doctest::Approx(0.05));
      CHECK((cam->body_T_cam.linear() - Eigen::Matrix3d::Identity()).norm() < 1e-12);
      auto T = read_sensor_T_BS(path, &diag);
      REQUIRE(T.has_value());
      CHECK(T->translation().x() == doctest::Approx(0.05));
    }
  }

  TEST_CASE("bad sensor.yaml variants name the line") {
    struct bad_case {
      const char* name;
      std::string text;
      int line;
      const char* what;
    };
    const std::string head_lines = std::string(k_sensor_head) + k_tbs_flat;  // 6 lines
    const bad_case cases[] = {
        {"k3",
         sensor_yaml(
             k_tbs_flat,
             k_intr +
                 "distortion_model: radtan\ndistortion_coefficients: [0.1, 0.0, 0.0, 0.0, 0.2]\n"),
         12, "non-zero k3"},
        {"three",
         sensor_yaml(
             k_tbs_flat,
             k_intr + "distortion_model: radtan\ndistortion_coefficients: [0.1, 0.0, 0.0]\n"),
         12, "needs 4 numbers"},
        {"none_with",
         sensor_yaml(
             k_tbs_flat,
             k_intr + "distortion_model: none\ndistortion_coefficients: [0.1, 0.0, 0.0, 0.0]\n"),
         11, "non-zero distortion"},
        {"fov", sensor_yaml(k_tbs_flat, k_intr + "distortion_model: fov\n"), 11, "not supported"},
        {"tbs15",
         sensor_yaml("T_BS:\n  data: [1.0, 0.0, 0.0, 0.05, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, "
                     "0.0, 0.0, 0.0]\n",
                     k_intr),
         4, "needs 16 numbers"},
        {"rows3", sensor_yaml("T_BS:\n  rows: 3\n  cols: 4\n  data: [1.0]\n", k_intr), 4,
         "rows must be 4"},
        {"model",
         sensor_yaml(k_tbs_flat,
                     "resolution: [1241, 376]\ncamera_model: omni\nintrinsics: [1, 1, 1, 1]\n"),
         8, "not supported"},
        {"res",
         sensor_yaml(
             k_tbs_flat,
             "resolution: [1241.5, 376]\ncamera_model: pinhole\nintrinsics: [1, 1, 1, 1]\n"),
         7, "resolution must be"},
    };
    (void)head_lines;
    for (const auto& c : cases) {
      const std::string name = c.name;
      CAPTURE(name);
      const std::string path = temp_root() + "/bad_" + name + ".yaml";
      write(path, c.text);
      std::string diag;
      auto cam = read_euroc_sensor_yaml(path, &diag);
      CHECK_FALSE(cam.has_value());
      CAPTURE(diag);
      CHECK(diag.find(path + ":" + std::to_string(c.line) + ":") == 0);
      CHECK(diag.find(c.what) != std::string::npos);
    }
  }
}
