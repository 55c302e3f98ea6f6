// quadnav rectify FOLDER --out DIR: stereo rectification of an EuRoC-format folder from its
// sensor.yaml calibrations (no calib3d), the rectified first pairs written as PNG, and the row
// offset of matched features before and after, as the check of the rectification.
#include <sys/stat.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>

#include "cli.hpp"
#include "quadnav/camera/calibration.hpp"
#include "quadnav/camera/euroc_folder.hpp"
#include "quadnav/camera/rectify.hpp"
#include "quadnav/image/opencv.hpp"
#include "quadnav/image/remap.hpp"
#include "quadnav/simd/backend.hpp"

namespace {

const char* const k_usage =
    "usage: quadnav rectify FOLDER --out DIR [--pairs N] [--alpha A] [--json]\n\n"
    "Rectifies the first N (default 5) stereo pairs of an EuRoC-format folder (FOLDER or\n"
    "FOLDER/mav0 holding cam0/ and cam1/ with sensor.yaml and data.csv). The rectification is\n"
    "Bouguet's, computed from the calibration; --alpha 0 (default) keeps only pixels valid in\n"
    "both images, 1 keeps every source pixel. Writes DIR/rect0_<t>.png, DIR/rect1_<t>.png and\n"
    "DIR/rectification.txt (K, R0, R1, P0, P1, baseline), and reports the median |row offset|\n"
    "of ORB matches (sub-pixel, by patch SSD) in the raw and in the rectified pairs, and the\n"
    "share within 1 px (the rest are mostly mismatches). Remap time is thread CPU time.\n";

double thread_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

bool is_dir(const std::string& p) {
  struct stat st {};
  return ::stat(p.c_str(), &st) == 0 && S_ISDIR(st.st_mode);
}

struct row_report {
  std::size_t matches = 0;
  double median = 0.0, within1 = 0.0;  // median |dy| and the share of matches with |dy| <= 1 px
};

row_report row_offsets(const std::vector<std::pair<cv::Mat, cv::Mat>>& pairs, bool rectified) {
  cv::Ptr<cv::ORB> orb = cv::ORB::create(1000);
  cv::BFMatcher bf(cv::NORM_HAMMING, true);
  std::vector<double> dy;
  for (const auto& [l, r] : pairs) {
    std::vector<cv::KeyPoint> kl, kr;
    cv::Mat dl, dr;
    orb->detectAndCompute(l, cv::noArray(), kl, dl);
    orb->detectAndCompute(r, cv::noArray(), kr, dr);
    if (dl.empty() || dr.empty()) continue;
    std::vector<cv::DMatch> m;
    bf.match(dl, dr, m);
    for (const auto& x : m) {
      const cv::Point2f a = kl[static_cast<std::size_t>(x.queryIdx)].pt;
      const cv::Point2f b = kr[static_cast<std::size_t>(x.trainIdx)].pt;
      const double disp = static_cast<double>(a.x - b.x);
      if (x.distance > 40.0f || std::abs(static_cast<double>(a.y - b.y)) > 30.0) continue;
      if (rectified && (disp < -1.0 || disp > 0.4 * l.cols)) continue;
      if (const auto off = quadnav::camera::refined_row_offset(
              quadnav::view_of(l), quadnav::view_of(r), static_cast<double>(a.x),
              static_cast<double>(a.y), static_cast<double>(b.x), static_cast<double>(b.y)))
        dy.push_back(std::abs(*off));
    }
  }
  row_report rep;
  rep.matches = dy.size();
  if (!dy.empty()) {
    std::sort(dy.begin(), dy.end());
    rep.median = dy[dy.size() / 2];
    rep.within1 = static_cast<double>(std::upper_bound(dy.begin(), dy.end(), 1.0) - dy.begin()) /
                  static_cast<double>(dy.size());
  }
  return rep;
}

void write_matrix(std::FILE* f, const char* name, const Eigen::MatrixXd& m) {
  std::fprintf(f, "%s: [", name);
  for (int r = 0; r < m.rows(); ++r)
    for (int c = 0; c < m.cols(); ++c)
      std::fprintf(f, "%s%.12g", r == 0 && c == 0 ? "" : ", ", m(r, c));
  std::fprintf(f, "]  # %dx%d row-major\n", static_cast<int>(m.rows()), static_cast<int>(m.cols()));
}

int run_rectify(int argc, char** argv) {
  quadnav_cli::args a(argc, argv, {"out", "pairs", "alpha"}, {"json"});
  const long npairs = a.get_int("pairs", 5, 1, 100000);
  const double alpha = a.get_double("alpha", 0.0, 0.0, 1.0);
  if (a.ok() && a.positional().size() != 1) a.fail("expected exactly one FOLDER");
  if (a.ok() && !a.has("out")) a.fail("--out DIR is required");
  if (int rc = quadnav_cli::handle_help_and_errors(a, k_usage); rc >= 0) return rc;
  std::string mav0 = a.positional()[0];
  if (is_dir(mav0 + "/mav0")) mav0 += "/mav0";
  const std::string out = a.get("out");
  if (!is_dir(out) && ::mkdir(out.c_str(), 0755) != 0) {
    std::fprintf(stderr, "error: cannot create %s\n", out.c_str());
    return 1;
  }
  std::string diag;
  auto calib = quadnav::camera::read_euroc_stereo(mav0, &diag);
  if (!calib) {
    std::fprintf(stderr, "error: %s\n", diag.empty() ? calib.error().message() : diag.c_str());
    return 1;
  }
  quadnav::camera::rectify_options opt;
  opt.alpha = alpha;
  using clk = std::chrono::steady_clock;
  const auto t0 = clk::now();
  auto rect = quadnav::camera::stereo_rectify(*calib, opt);
  if (!rect) {
    std::fprintf(stderr, "error: %s\n", rect.error().message());
    return 1;
  }
  auto tab0 = quadnav::camera::make_rectify_table(*rect, calib->cam0, 0);
  auto tab1 = quadnav::camera::make_rectify_table(*rect, calib->cam1, 1);
  if (!tab0 || !tab1) {
    std::fprintf(stderr, "error: %s\n", (!tab0 ? tab0 : tab1).error().message());
    return 1;
  }
  const double setup_ms = std::chrono::duration<double, std::milli>(clk::now() - t0).count();
  auto list = quadnav::camera::list_euroc_stereo_pairs(mav0);
  if (!list) {
    std::fprintf(stderr, "error: %s: %s\n", mav0.c_str(), list.error().message());
    return 1;
  }
  std::vector<std::pair<cv::Mat, cv::Mat>> raw, rectified;
  std::vector<double> remap_ms;
  for (std::size_t i = 0; i < list->size() && raw.size() < static_cast<std::size_t>(npairs); ++i) {
    const auto& p = (*list)[i];
    cv::Mat l = cv::imread(p.left, cv::IMREAD_GRAYSCALE),
            r = cv::imread(p.right, cv::IMREAD_GRAYSCALE);
    if (l.empty() || r.empty() || l.cols != calib->cam0.width || l.rows != calib->cam0.height ||
        r.cols != calib->cam1.width || r.rows != calib->cam1.height) {
      std::fprintf(stderr, "error: %s or its pair is unreadable or not the calibrated size\n",
                   p.left.c_str());
      return 1;
    }
    cv::Mat rl(rect->height, rect->width, CV_8UC1), rr(rect->height, rect->width, CV_8UC1);
    const double a0 = thread_seconds();
    const auto s0 = quadnav::image::remap(*tab0, quadnav::view_of(l), quadnav::view_of(rl));
    const auto s1 = quadnav::image::remap(*tab1, quadnav::view_of(r), quadnav::view_of(rr));
    remap_ms.push_back(0.5e3 * (thread_seconds() - a0));
    if (!s0.ok() || !s1.ok()) {
      std::fprintf(stderr, "error: remap: %s\n", (!s0.ok() ? s0 : s1).message());
      return 1;
    }
    const std::string ts = std::to_string(p.timestamp_ns);
    if (!cv::imwrite(out + "/rect0_" + ts + ".png", rl) ||
        !cv::imwrite(out + "/rect1_" + ts + ".png", rr)) {
      std::fprintf(stderr, "error: cannot write images into %s\n", out.c_str());
      return 1;
    }
    raw.emplace_back(l, r);
    rectified.emplace_back(rl, rr);
  }
  std::FILE* f = std::fopen((out + "/rectification.txt").c_str(), "w");
  if (f == nullptr) {
    std::fprintf(stderr, "error: cannot write %s/rectification.txt\n", out.c_str());
    return 1;
  }
  std::fprintf(f, "# quadnav rectify %s (alpha %.3f); x_rect_i = R_i x_cam_i\n", mav0.c_str(),
               alpha);
  std::fprintf(f, "width: %d\nheight: %d\nbaseline_m: %.9f\n", rect->width, rect->height,
               rect->baseline);
  write_matrix(f, "K", rect->K());
  write_matrix(f, "R0", rect->rect0_R_cam0);
  write_matrix(f, "R1", rect->rect1_R_cam1);
  write_matrix(f, "P0", rect->P0());
  write_matrix(f, "P1", rect->P1());
  std::fclose(f);
  const row_report before = row_offsets(raw, false), after = row_offsets(rectified, true);
  std::sort(remap_ms.begin(), remap_ms.end());
  const double med_remap = remap_ms[remap_ms.size() / 2];
  if (a.flag("json")) {
    std::printf(
        "{\"folder\": \"%s\", \"pairs\": %zu, \"alpha\": %.3f, \"width\": %d, \"height\": %d, "
        "\"f\": %.6f, \"cx\": %.6f, \"cy\": %.6f, \"baseline_m\": %.6f, \"setup_ms\": %.3f, "
        "\"remap_ms_median\": %.4f, \"backend\": \"%s\", "
        "\"raw\": {\"matches\": %zu, \"median_abs_row_offset_px\": %.4f, \"share_within_1px\": "
        "%.4f}, "
        "\"rectified\": {\"matches\": %zu, \"median_abs_row_offset_px\": %.4f, "
        "\"share_within_1px\": %.4f}}\n",
        mav0.c_str(), raw.size(), alpha, rect->width, rect->height, rect->f, rect->cx, rect->cy,
        rect->baseline, setup_ms, med_remap, quadnav::simd::best_backend_name(), before.matches,
        before.median, before.within1, after.matches, after.median, after.within1);
  } else {
    std::printf("%s: %zu stereo pairs rectified into %s (alpha %.2f)\n", mav0.c_str(), raw.size(),
                out.c_str(), alpha);
    std::printf("  rectified camera: %dx%d, f %.2f px, centre (%.2f, %.2f), baseline %.4f m\n",
                rect->width, rect->height, rect->f, rect->cx, rect->cy, rect->baseline);
    std::printf("  set-up (rectification + 2 tables) %.1f ms; remap %.3f ms CPU per image (%s)\n",
                setup_ms, med_remap, quadnav::simd::best_backend_name());
    std::printf(
        "  |row offset| of ORB matches: raw median %.3f px (%.0f%% within 1 px, %zu matches); "
        "rectified median %.3f px (%.0f%% within 1 px, %zu matches)\n",
        before.median, 100 * before.within1, before.matches, after.median, 100 * after.within1,
        after.matches);
  }
  return 0;
}

}  // namespace

QUADNAV_COMMAND("rectify",
                "stereo rectification of an EuRoC folder, with the row offset of matches",
                run_rectify);
