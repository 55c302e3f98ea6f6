// quadnav-test: imgcodecs labels=slow
// `quadnav replay`'s pipeline (examples/desktop/experiment_images.hpp, run_replay_pipeline) on
// data it has never seen, rendered from the seeded renderer
// (vo/rendered_sequence.hpp, shared with test_rendered) and written here as EuRoC-format folders
// the way other tools write them:
//  - a frame-skipped copy (every 3rd frame of 20 Hz: 6.7 Hz, 3x the motion per frame) of a
//    512x512 rig, the worst case of docs/vo.md's table of rendered sequences (5.6 % of the path
//    with retry_match_ratio 0 at seed 34): tracked >= 95 % of the frames, ATE < 2 % of the path;
//  - a "converted" folder: 16-bit PNGs holding 12-bit values on cam0, RGB PNGs on cam1, cam1's
//    data.csv without a header, with CRLF and spaces and two rows fewer, one cam0 image file
//    absent, sensor.yaml without distortion keys and T_BS as Kalibr-style rows, and position-only
//    ground truth of a prism 0.1 m off the body (leica0 with its sensor.yaml): every pair
//    left out is counted, the rest tracks within the ATE bound (computed at the prism);
//  - a copy whose first 1.5 s are black: the VO initialises late, on the first lit frame.
// Seeds 37-39 (held out from all tuning: docs/vo.md, "Data it has never seen"). About 20 s of CPU
// natively (95 s wall on the loaded 2-core machine); labels=slow: not run under qemu.
#pragma GCC diagnostic ignored \
    "-Wmaybe-uninitialized"  // GCC 12 false positive in AVX-512 intrinsics
#include <doctest/doctest.h>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>
#include <sys/stat.h>
#include <unistd.h>
#include <vector>

#include "../../examples/desktop/experiment_images.hpp"
#include "test_support.hpp"
#include "vo/rendered_sequence.hpp"

using namespace quadnav;

namespace {

std::string temp_root() {
  static const std::string root = [] {
    std::string r = "/tmp/quadnav_test_replay_stress_" + std::to_string(::getpid());
    ::mkdir(r.c_str(), 0755);
    return r;
  }();
  return root;
}

void mkdirs(const std::string& p) {
  for (std::size_t i = 1; i <= p.size(); ++i)
    if (i == p.size() || p[i] == '/') ::mkdir(p.substr(0, i).c_str(), 0755);
}

void write(const std::string& path, const std::string& text) {
  std::ofstream(path, std::ios::binary) << text;
}

using vo_test::rendered_sequence;

/// `seconds` of the patrol by day at `width` x `height` with seed `seed`.
rendered_sequence render_sequence(double seconds, int width, int height, std::uint64_t seed) {
  vo_test::sequence_options o;
  o.seconds = seconds;
  o.width = width;
  o.height = height;
  o.seed = seed;
  return vo_test::render_patrol(o);
}

/// The EuRoC timestamp of frame index `i` (t = 0.05 (i + 1) s, from 1 s).
std::int64_t stamp_ns(std::size_t i) {
  return 1000000000LL + 50000000LL * static_cast<std::int64_t>(i + 1);
}

/// An OpenCV header on `img`'s pixels (no copy).
cv::Mat mat_of(const gray8_image& img) {
  return cv::Mat(img.height(), img.width(), CV_8UC1, const_cast<std::uint8_t*>(img.data()),
                 static_cast<std::size_t>(img.stride()));
}

std::string tbs_flat(const Eigen::Isometry3d& T) {
  std::ostringstream s;
  s.precision(17);
  s << "T_BS:\n  cols: 4\n  rows: 4\n  data: [";
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) s << T.matrix()(r, c) << (r == 3 && c == 3 ? "]\n" : ", ");
  return s.str();
}
std::string tbs_rows(const Eigen::Isometry3d& T) {
  std::ostringstream s;
  s.precision(17);
  s << "T_BS:\n";
  for (int r = 0; r < 4; ++r)
    s << "- [" << T.matrix()(r, 0) << ", " << T.matrix()(r, 1) << ", " << T.matrix()(r, 2) << ", "
      << T.matrix()(r, 3) << "]\n";
  return s.str();
}

std::string sensor_yaml(const camera::camera_calibration& c, bool converted) {
  std::ostringstream s;
  s.precision(17);
  s << "%YAML:1.0\nsensor_type: camera\ncomment: rendered by the quadnav test\n"
    << (converted ? tbs_rows(c.body_T_cam) : tbs_flat(c.body_T_cam)) << "rate_hz: 20\n"
    << "resolution: [" << c.width << ", " << c.height << "]\ncamera_model: pinhole\n"
    << "intrinsics: [" << c.model.params[0] << ", " << c.model.params[1] << ", "
    << c.model.params[2] << ", " << c.model.params[3] << "]\n";
  if (!converted)
    s << "distortion_model: radial-tangential\ndistortion_coefficients: [0, 0, 0, 0]\n";
  return s.str();
}

/// How a folder is written.
struct folder_options {
  int keep_every = 1;        ///< frame skipping
  bool converted = false;    ///< the "converted by another tool" variant (file comment)
  double black_seconds = 0;  ///< black images at the start
};

/// Writes `seq` as an EuRoC-format folder; returns the folder.
std::string write_folder(const rendered_sequence& seq, const std::string& name,
                         const folder_options& fo) {
  const std::string root = temp_root() + "/" + name, mav0 = root + "/mav0";
  for (const char* c : {"cam0", "cam1"}) mkdirs(mav0 + "/" + c + "/data");
  write(mav0 + "/cam0/sensor.yaml", sensor_yaml(seq.rig.cam0, fo.converted));
  write(mav0 + "/cam1/sensor.yaml", sensor_yaml(seq.rig.cam1, fo.converted));
  std::string csv0 = "#timestamp [ns],filename\n", csv1 = fo.converted ? "" : csv0;
  std::string gt;
  const Eigen::Isometry3d body_T_prism(Eigen::Translation3d(0.02, -0.03, 0.1));
  std::size_t kept = 0;
  for (std::size_t i = 0; i < seq.t.size(); ++i) {
    const std::int64_t t = stamp_ns(i);
    const std::string stamp = std::to_string(t);
    if (fo.converted) {
      const Eigen::Vector3d p = (seq.world_T_body[i] * body_T_prism).translation();
      char line[160];
      std::snprintf(line, sizeof line, "%s,%.9f,%.9f,%.9f\n", stamp.c_str(), p.x(), p.y(), p.z());
      gt += line;
    } else {
      const Eigen::Quaterniond q(seq.world_T_body[i].linear());
      const Eigen::Vector3d p = seq.world_T_body[i].translation();
      char line[200];
      std::snprintf(line, sizeof line, "%.9f %.9f %.9f %.9f %.9f %.9f %.9f %.9f\n",
                    static_cast<double>(t) * 1e-9, p.x(), p.y(), p.z(), q.x(), q.y(), q.z(), q.w());
      gt += line;
    }
    if (i % static_cast<std::size_t>(fo.keep_every) != 0) continue;
    ++kept;
    const bool black = static_cast<double>(t - stamp_ns(0)) < fo.black_seconds * 1e9;
    cv::Mat l = mat_of(seq.left[i]), r = mat_of(seq.right[i]);
    if (black) {
      l = cv::Mat::zeros(l.size(), CV_8UC1);
      r = cv::Mat::zeros(r.size(), CV_8UC1);
    }
    if (fo.converted) {
      cv::Mat l16, r3;
      l.convertTo(l16, CV_16U, 16.0);  // a 12-bit camera in a 16-bit file
      cv::Mat ch[] = {r, r, r};
      cv::merge(ch, 3, r3);
      REQUIRE(cv::imwrite(mav0 + "/cam0/data/" + stamp + ".png", l16));
      REQUIRE(cv::imwrite(mav0 + "/cam1/data/frame_" + stamp + ".png", r3));
      csv0 += stamp + "," + stamp + ".png\n";
      if (kept != 10 && kept != 11) csv1 += " " + stamp + " , frame_" + stamp + ".png\r\n";
    } else {
      REQUIRE(cv::imwrite(mav0 + "/cam0/data/" + stamp + ".png", l));
      REQUIRE(cv::imwrite(mav0 + "/cam1/data/" + stamp + ".png", r));
      csv0 += stamp + "," + stamp + ".png\n";
      csv1 += stamp + "," + stamp + ".png\n";
    }
  }
  write(mav0 + "/cam0/data.csv", csv0);
  write(mav0 + "/cam1/data.csv", csv1);
  if (fo.converted) {
    std::remove((mav0 + "/cam0/data/" + std::to_string(stamp_ns(20)) + ".png").c_str());
    mkdirs(mav0 + "/leica0");
    write(mav0 + "/leica0/data.csv", "#timestamp [ns],p_x [m],p_y [m],p_z [m]\n" + gt);
    write(mav0 + "/leica0/sensor.yaml", "sensor_type: position\n" + tbs_flat(body_T_prism));
  } else {
    write(root + "/groundtruth_tum.txt", "# t x y z qx qy qz qw\n" + gt);
  }
  return root;
}

quadnav_cli::replay_result replay(const std::string& folder) {
  quadnav_cli::replay_options o;
  o.folder = folder;
  o.fuse = false;
  quadnav_cli::replay_result r;
  std::string err;
  REQUIRE_MESSAGE(quadnav_cli::run_replay_pipeline(o, r, err), err);
  MESSAGE(folder << ": " << r.width << "x" << r.height << ", " << r.tracked << "/" << r.frames
                 << " tracked, " << r.before_init << " before the first map, ATE "
                 << 100.0 * r.vo_ate.rmse << " cm (" << r.vo_ate.percent_of_path() << " % of "
                 << r.vo_ate.path_length << " m)");
  return r;
}

}  // namespace

TEST_SUITE("vo/replay_stress") {
  TEST_CASE(
      "512x512, every 3rd frame (6.7 Hz, 3x the motion per frame): >= 95 % tracked, ATE < 2 %") {
    const rendered_sequence seq = render_sequence(6.0, 512, 512, 37);
    folder_options fo;
    fo.keep_every = 3;
    const auto r = replay(write_folder(seq, "x3", fo));
    CHECK(r.frames == 40);
    CHECK(r.tracked_share() >= 0.95);
    REQUIRE(r.vo_ate.valid);
    CHECK(r.vo_ate.path_length > 1.0);
    CHECK(r.vo_ate.percent_of_path() < 2.0);
  }

  TEST_CASE(
      "a folder converted by another tool: 16-bit and RGB PNGs, CRLF, absent rows and files, "
      "leica0") {
    const rendered_sequence seq = render_sequence(3.0, 512, 384, 38);
    folder_options fo;
    fo.converted = true;
    const auto r = replay(write_folder(seq, "converted", fo));
    CHECK(r.input.cam0_rows == 60);
    CHECK(r.input.cam1_rows == 58);
    CHECK(r.input.only_cam0 == 2);
    CHECK(r.input.missing_files == 1);
    CHECK(r.input.pairs == 57);
    CHECK(r.frames == 57);
    CHECK(r.unreadable == 0);
    CHECK(r.bad_size == 0);
    CHECK(r.tracked_share() >= 0.95);
    CHECK(r.gt_position_only);
    CHECK(r.ground_truth.find("leica0") != std::string::npos);
    REQUIRE(r.vo_ate.valid);
    CHECK(r.vo_ate.percent_of_path() < 2.0);
  }

  TEST_CASE("the first 1.5 s black: the VO initialises on the first lit frame") {
    const rendered_sequence seq = render_sequence(4.0, 376, 240, 39);
    folder_options fo;
    fo.black_seconds = 1.5;
    const auto r = replay(write_folder(seq, "black", fo));
    CHECK(r.frames == 80);
    CHECK(r.before_init == 30);
    CHECK(r.tracked + r.before_init == r.frames);
    REQUIRE(r.vo_ate.valid);
    CHECK(r.vo_ate.percent_of_path() < 2.0);
  }
}
