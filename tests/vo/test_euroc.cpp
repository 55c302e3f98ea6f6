// quadnav-test: imgcodecs labels=slow
#pragma GCC diagnostic ignored \
    "-Wmaybe-uninitialized"  // GCC 12 false positive in AVX-512 intrinsics
// The whole stereo VO pipeline (ORB on both raw images, keypoint rectification, row matching,
// tracking) on real EuRoC V1_01_easy frames: the platform is almost static, so the VO motion
// must follow the Vicon ground truth within 1 cm; a black stretch inserted in the middle must be
// survived (lost, then relocalised or re-initialised); no heap per frame after warm-up.
#include <doctest/doctest.h>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "quadnav/camera/calibration.hpp"
#include "quadnav/camera/rectify.hpp"
#include "quadnav/image/opencv.hpp"
#include "quadnav/metrics/trajectory_io.hpp"
#include "quadnav/vo/frontend.hpp"
#include "quadnav/vo/tracker.hpp"
#include "test_support.hpp"

using namespace quadnav;

namespace {

struct pair_frame {
  double t;
  cv::Mat left, right;
};

std::vector<pair_frame> load_pairs(const std::string& mav0) {
  std::vector<pair_frame> out;
  std::ifstream csv(mav0 + "/cam0/data.csv");
  std::string line;
  while (std::getline(csv, line)) {
    if (line.empty() || line[0] == '#') continue;
    const auto comma = line.find(',');
    if (comma == std::string::npos) continue;
    const std::string stamp = line.substr(0, comma);
    const std::string l = mav0 + "/cam0/data/" + stamp + ".png";
    const std::string r = mav0 + "/cam1/data/" + stamp + ".png";
    if (!quadnav_test::file_exists(l) || !quadnav_test::file_exists(r)) continue;
    pair_frame f;
    f.t = std::stod(stamp) * 1e-9;
    f.left = cv::imread(l, cv::IMREAD_GRAYSCALE);
    f.right = cv::imread(r, cv::IMREAD_GRAYSCALE);
    if (!f.left.empty() && !f.right.empty()) out.push_back(f);
  }
  return out;
}

Eigen::Isometry3d pose_of(const metrics::stamped_pose& s) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = s.q.normalized().toRotationMatrix();
  T.translation() = s.p;
  return T;
}

/// Nearest ground-truth pose (the Vicon runs at 200 Hz: within 2.5 ms).
Eigen::Isometry3d gt_at(const metrics::trajectory& gt, double t) {
  auto it = std::lower_bound(gt.poses.begin(), gt.poses.end(), t,
                             [](const metrics::stamped_pose& p, double x) { return p.t < x; });
  if (it == gt.poses.end()) --it;
  if (it != gt.poses.begin() && std::abs((it - 1)->t - t) < std::abs(it->t - t)) --it;
  return pose_of(*it);
}

struct run_stats {
  double max_error = 0, final_error = 0;
  std::size_t tracked = 0, frames = 0, lost = 0;
  int relocalised = 0, reinitialised = 0;
  long long allocations = 0;
};

/// Runs the pipeline over `pairs` (with `blank` black frames inserted after frame `blank_at`)
/// and compares the VO motion with the ground truth's, both in the rectified left camera frame
/// of the first frame.
run_stats run(const std::string& dir, const std::vector<pair_frame>& pairs, int blank_at,
              int blank) {
  run_stats st;
  auto calib = camera::read_euroc_stereo(dir + "/mav0");
  REQUIRE(calib.has_value());
  auto rect = camera::stereo_rectify(*calib);
  REQUIRE(rect.has_value());
  auto gt = metrics::read_tum(dir + "/groundtruth_tum.txt");
  REQUIRE(gt.has_value());
  vo::stereo_frontend<> fe(*calib, *rect);
  REQUIRE(fe.prepare(pairs[0].left.cols, pairs[0].left.rows).ok());
  vo::stereo_tracker tr(fe.camera());
  REQUIRE(tr.init_status().ok());
  const Eigen::Isometry3d body_T_rect =
      calib->cam0.body_T_cam * Eigen::Isometry3d(rect->rect0_R_cam0.transpose());
  const Eigen::Isometry3d gt0 = gt_at(*gt, pairs[0].t) * body_T_rect;
  const cv::Mat black = cv::Mat::zeros(pairs[0].left.rows, pairs[0].left.cols, CV_8UC1);
  Eigen::Isometry3d vo0 = Eigen::Isometry3d::Identity();
  double t_shift = 0;
  int k = 0;
  for (std::size_t i = 0; i < pairs.size(); ++i) {
    for (int b = 0; b < (static_cast<int>(i) == blank_at ? blank : 0); ++b) {
      // Black frames between two real ones, on their own timestamps.
      auto feats = fe.process(quadnav::view_of(black), quadnav::view_of(black));
      REQUIRE(feats.has_value());
      CHECK(feats->size() == 0);
      auto r = tr.track(pairs[i].t + t_shift, *feats);
      REQUIRE(r.has_value());
      CHECK(r->state == vo::tracking_state::lost);
      t_shift += 0.05;
    }
    quadnav_test::alloc_counter a;
    auto feats = fe.process(quadnav::view_of(pairs[i].left), quadnav::view_of(pairs[i].right));
    REQUIRE(feats.has_value());
    auto r = tr.track(pairs[i].t + t_shift, *feats);
    REQUIRE(r.has_value());
    if (k >= 3) st.allocations += a.count();
    ++k;
    ++st.frames;
    if (r->event == vo::track_event::relocalized) ++st.relocalised;
    if (r->event == vo::track_event::reinitialized) ++st.reinitialised;
    if (r->state != vo::tracking_state::tracking) {
      ++st.lost;
      continue;
    }
    ++st.tracked;
    if (i == 0) vo0 = r->world_T_cam;
    const Eigen::Isometry3d rel_vo = vo0.inverse() * r->world_T_cam;
    const Eigen::Isometry3d rel_gt = gt0.inverse() * gt_at(*gt, pairs[i].t) * body_T_rect;
    const double e = (rel_vo.translation() - rel_gt.translation()).norm();
    st.max_error = std::max(st.max_error, e);
    st.final_error = e;
  }
  return st;
}

}  // namespace

TEST_SUITE("vo/euroc") {
  TEST_CASE("static V1_01_easy mini (1 s, shipped): drift under 1 cm, no heap per frame") {
    const std::string dir = quadnav_test::test_data("euroc/V1_01_easy_mini");
    QUADNAV_REQUIRE_DATA(dir + "/mav0/cam0/data.csv");
    const auto pairs = load_pairs(dir + "/mav0");
    REQUIRE(pairs.size() >= 10);
    const run_stats st = run(dir, pairs, -1, 0);
    MESSAGE("mini: " << st.tracked << "/" << st.frames << " tracked, max error " << st.max_error
                     << " m, final " << st.final_error << " m");
    CHECK(st.tracked == st.frames);
    CHECK(st.max_error < 0.01);
    CHECK(st.allocations == 0);
  }

  TEST_CASE(
      "static V1_01_easy mini with a black stretch: lost, then tracking again, drift < 1 cm") {
    const std::string dir = quadnav_test::test_data("euroc/V1_01_easy_mini");
    QUADNAV_REQUIRE_DATA(dir + "/mav0/cam0/data.csv");
    const auto pairs = load_pairs(dir + "/mav0");
    REQUIRE(pairs.size() >= 10);
    const run_stats st = run(dir, pairs, 8, 8);
    MESSAGE("mini + 8 black frames: " << st.tracked << "/" << st.frames << " real frames tracked, "
                                      << st.relocalised << " relocalisations, " << st.reinitialised
                                      << " re-initialisations, max error " << st.max_error << " m");
    CHECK(st.relocalised + st.reinitialised >= 1);
    CHECK(st.tracked + 1 >= st.frames);  // at most the first frame after the stretch is lost
    CHECK(st.max_error < 0.01);
  }

  TEST_CASE("static V1_01_easy micro (4.7 s, ../shared): drift under 1 cm, with a black stretch") {
    const std::string dir = quadnav_test::shared_data("euroc/V1_01_easy_micro");
    QUADNAV_REQUIRE_DATA(dir + "/mav0/cam0/data.csv");
    const auto pairs = load_pairs(dir + "/mav0");
    REQUIRE(pairs.size() >= 50);
    const run_stats st = run(dir, pairs, -1, 0);
    MESSAGE("micro: " << st.tracked << "/" << st.frames << " tracked, max error " << st.max_error
                      << " m, final " << st.final_error << " m");
    CHECK(st.tracked == st.frames);
    CHECK(st.max_error < 0.01);
    CHECK(st.allocations == 0);
    const run_stats sb = run(dir, pairs, 40, 20);
    MESSAGE("micro + 20 black frames: " << sb.tracked << "/" << sb.frames << " tracked, max error "
                                        << sb.max_error << " m");
    CHECK(sb.relocalised + sb.reinitialised >= 1);
    CHECK(sb.max_error < 0.01);
  }
}
