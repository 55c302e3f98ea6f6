// quadnav-test: imgcodecs
// Stereo rectification: geometry against independent math (rows of projected 3-D points, the
// disparity-depth relation, rotations), the remap tables, and the real EuRoC stereo pairs:
// ORB matches between the rectified images lie on the same row (median offset < 0.5 px).
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>

#include "quadnav/camera/calibration.hpp"
#include "quadnav/camera/euroc_folder.hpp"
#include "quadnav/camera/rectify.hpp"
#include "quadnav/image/remap.hpp"
#include "test_support.hpp"

using namespace quadnav;
using namespace quadnav::camera;

namespace {

std::string euroc_mini() { return quadnav_test::test_data("euroc/V1_01_easy_mini/mav0"); }

stereo_calibration euroc_calib() {
  auto s = read_euroc_stereo(euroc_mini());
  REQUIRE(s.has_value());
  return *s;
}

// An equidistant (fisheye) pair with a 6.4 cm baseline and a small relative rotation.
stereo_calibration fisheye_calib() {
  stereo_calibration s;
  any_camera<double>::params_t p0, p1;
  p0 << 285.7, 286.1, 418.3, 401.9, -0.0105, 0.0474, -0.0442, 0.0079;
  p1 << 284.9, 285.3, 425.2, 398.4, -0.0110, 0.0480, -0.0450, 0.0081;
  s.cam0.model = any_camera<double>(model_kind::equidistant, p0);
  s.cam1.model = any_camera<double>(model_kind::equidistant, p1);
  s.cam0.width = s.cam1.width = 848;
  s.cam0.height = s.cam1.height = 800;
  s.cam1_T_cam0 = Eigen::Isometry3d::Identity();
  s.cam1_T_cam0.linear() =
      Eigen::AngleAxisd(0.02, Eigen::Vector3d(0.3, 1.0, -0.2).normalized()).toRotationMatrix();
  s.cam1_T_cam0.translation() = Eigen::Vector3d(-0.064, 0.0015, -0.001);
  return s;
}

// Random points seen by both cameras; checks rows, depth and disparity through rectify_point.
void check_rectified_geometry(const stereo_calibration& s, const stereo_rectification& r) {
  std::mt19937 rng(9);
  std::uniform_real_distribution<double> U(-1.0, 1.0);
  int checked = 0;
  double worst_row = 0.0, worst_depth = 0.0;
  for (int i = 0; i < 3000 && checked < 500; ++i) {
    const double z = 0.5 + 9.5 * (0.5 + 0.5 * U(rng));
    const Eigen::Vector3d P0(U(rng) * z * 0.8, U(rng) * z * 0.6, z);
    const Eigen::Vector3d P1 = s.cam1_T_cam0 * P0;
    Eigen::Vector2d a = Eigen::Vector2d::Zero(), b = Eigen::Vector2d::Zero();
    if (!s.cam0.model.project(P0, a).ok() || !s.cam1.model.project(P1, b).ok()) continue;
    if (a.x() < 0 || a.y() < 0 || a.x() > s.cam0.width - 1 || a.y() > s.cam0.height - 1) continue;
    if (b.x() < 0 || b.y() < 0 || b.x() > s.cam1.width - 1 || b.y() > s.cam1.height - 1) continue;
    Eigen::Vector2d ra = Eigen::Vector2d::Zero(), rb = Eigen::Vector2d::Zero();
    REQUIRE(rectify_point(r, s.cam0, 0, a, ra).ok());
    REQUIRE(rectify_point(r, s.cam1, 1, b, rb).ok());
    worst_row = std::max(worst_row, std::abs(ra.y() - rb.y()));
    const double depth = (r.rect0_R_cam0 * P0).z();
    worst_depth = std::max(worst_depth,
                           std::abs(r.depth_from_disparity(ra.x() - rb.x()) - depth) / depth);
    ++checked;
  }
  CHECK(checked == 500);
  CHECK(worst_row < 1e-6);
  CHECK(worst_depth < 1e-6);
  // Both rectifying matrices are rotations and the rectified pair differs by a pure x shift.
  for (const Eigen::Matrix3d& R : {r.rect0_R_cam0, r.rect1_R_cam1}) {
    CHECK((R.transpose() * R - Eigen::Matrix3d::Identity()).norm() < 1e-12);
    CHECK(R.determinant() == doctest::Approx(1.0));
  }
  const Eigen::Matrix3d rel = r.rect1_R_cam1 * s.cam1_T_cam0.linear() * r.rect0_R_cam0.transpose();
  CHECK((rel - Eigen::Matrix3d::Identity()).norm() < 1e-12);
  const Eigen::Vector3d c1 = r.rect0_R_cam0 * (s.cam1_T_cam0.inverse().translation());
  CHECK(c1.x() == doctest::Approx(r.baseline).epsilon(1e-12));
  CHECK(std::abs(c1.y()) < 1e-12);
  CHECK(std::abs(c1.z()) < 1e-12);
}

struct row_stats {
  double median_abs_dy = 1e9;
  std::size_t matches = 0;
};

// Sub-pixel row offset of a match: the 9x9 patch around the (rounded) left point is compared by
// SSD with right patches at integer shifts within +-2 px of the (rounded) right point; a
// parabola through the best score and its vertical neighbours gives the sub-pixel row.
// ORB's level-0 keypoints sit on integer pixels, so the raw keypoint rows alone could not show
// an offset below 1 px. Returns false near borders or when the minimum is on the window's edge.
bool refined_row_offset(const cv::Mat& L, const cv::Mat& R, cv::Point2f a, cv::Point2f b,
                        double& dy) {
  const int h = 4, s = 2;
  const int ax = static_cast<int>(std::lround(a.x)), ay = static_cast<int>(std::lround(a.y));
  const int bx = static_cast<int>(std::lround(b.x)), by = static_cast<int>(std::lround(b.y));
  if (ax < h || ay < h || ax + h >= L.cols || ay + h >= L.rows) return false;
  if (bx < h + s || by < h + s + 1 || bx + h + s >= R.cols || by + h + s + 1 >= R.rows) return false;
  double ssd[2 * s + 3][2 * s + 1];
  for (int oy = -s - 1; oy <= s + 1; ++oy) {
    for (int ox = -s; ox <= s; ++ox) {
      double acc = 0.0;
      for (int y = -h; y <= h; ++y)
        for (int x = -h; x <= h; ++x) {
          const double d = static_cast<double>(L.at<std::uint8_t>(ay + y, ax + x)) -
                           static_cast<double>(R.at<std::uint8_t>(by + oy + y, bx + ox + x));
          acc += d * d;
        }
      ssd[oy + s + 1][ox + s] = acc;
    }
  }
  int best_y = 0, best_x = 0;
  for (int oy = -s; oy <= s; ++oy)
    for (int ox = -s; ox <= s; ++ox)
      if (ssd[oy + s + 1][ox + s] < ssd[best_y + s + 1][best_x + s]) best_y = oy, best_x = ox;
  if (std::abs(best_y) == s || std::abs(best_x) == s) return false;
  const double m = ssd[best_y + s][best_x + s], c = ssd[best_y + s + 1][best_x + s],
               p = ssd[best_y + s + 2][best_x + s];
  const double den = m - 2 * c + p;
  if (!(den > 0)) return false;
  const double sub = best_y + 0.5 * (m - p) / den;
  dy = static_cast<double>(ay) - (static_cast<double>(by) + sub);
  return true;
}

// ORB + brute-force Hamming with cross check; matches with distance <= 40 and |dy| < 30 px
// (a loose gate against gross mismatches) are refined to sub-pixel rows.
row_stats match_rows(const std::vector<std::pair<cv::Mat, cv::Mat>>& pairs, bool rectified) {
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
      if (rectified && (disp < -1.0 || disp > 150.0)) continue;
      double d = 0.0;
      if (refined_row_offset(l, r, a, b, d)) dy.push_back(std::abs(d));
    }
  }
  row_stats st;
  st.matches = dy.size();
  if (!dy.empty()) {
    std::nth_element(dy.begin(), dy.begin() + static_cast<std::ptrdiff_t>(dy.size() / 2), dy.end());
    st.median_abs_dy = dy[dy.size() / 2];
  }
  return st;
}

cv::Mat remap_image(const image::remap_table& t, const cv::Mat& src) {
  cv::Mat out(t.dst_height(), t.dst_width(), CV_8UC1);
  const const_gray8_view in(src.ptr<std::uint8_t>(), src.cols, src.rows,
                            static_cast<std::ptrdiff_t>(src.step));
  const gray8_view o(out.ptr<std::uint8_t>(), out.cols, out.rows,
                     static_cast<std::ptrdiff_t>(out.step));
  REQUIRE(image::remap(t, in, o).ok());
  return out;
}

void check_real_pairs(const std::string& mav0, std::size_t step, const char* label) {
  auto calib = read_euroc_stereo(mav0);
  REQUIRE(calib.has_value());
  auto rect = stereo_rectify(*calib);
  REQUIRE(rect.has_value());
  auto t0 = make_rectify_table(*rect, calib->cam0, 0);
  auto t1 = make_rectify_table(*rect, calib->cam1, 1);
  REQUIRE(t0.has_value());
  REQUIRE(t1.has_value());
  auto list = list_euroc_stereo_pairs(mav0);
  REQUIRE(list.has_value());
  std::vector<std::pair<cv::Mat, cv::Mat>> raw, rectified;
  for (std::size_t i = 0; i < list->size(); i += step) {
    const auto& p = (*list)[i];
    cv::Mat l = cv::imread(p.left, cv::IMREAD_GRAYSCALE), r = cv::imread(p.right, cv::IMREAD_GRAYSCALE);
    REQUIRE(!l.empty());
    REQUIRE(!r.empty());
    raw.emplace_back(l, r);
    rectified.emplace_back(remap_image(*t0, l), remap_image(*t1, r));
  }
  const row_stats before = match_rows(raw, false);
  const row_stats after = match_rows(rectified, true);
  MESSAGE(std::string(label) << ": " << raw.size() << " pairs; median |row offset| of ORB matches: raw "
                << before.median_abs_dy << " px (" << before.matches << " matches), rectified "
                << after.median_abs_dy << " px (" << after.matches << " matches)");
  CHECK(after.matches >= 100 * raw.size());
  CHECK(after.median_abs_dy < 0.5);
  CHECK(after.median_abs_dy < before.median_abs_dy);
}

}  // namespace

TEST_SUITE("camera/rectify") {
  TEST_CASE("EuRoC pair: rows, depth and rotations agree with the projective geometry") {
    const auto s = euroc_calib();
    for (double alpha : {0.0, 0.5, 1.0}) {
      CAPTURE(alpha);
      rectify_options o;
      o.alpha = alpha;
      auto r = stereo_rectify(s, o);
      REQUIRE(r.has_value());
      CHECK(r->baseline == doctest::Approx(0.1101).epsilon(0.01));
      CHECK(r->width == 752);
      CHECK(r->height == 480);
      check_rectified_geometry(s, *r);
      // P matrices (OpenCV convention): P1 projects rectified-cam0 points into image 1.
      const Eigen::Vector4d X(0.3, -0.2, 4.0, 1.0);
      const Eigen::Vector3d p0 = r->P0() * X, p1 = r->P1() * X;
      CHECK(p0.y() / p0.z() == doctest::Approx(p1.y() / p1.z()));
      CHECK(p0.x() / p0.z() - p1.x() / p1.z() == doctest::Approx(r->f * r->baseline / 4.0));
    }
  }

  TEST_CASE("equidistant pair with rotation: rows and depth agree") {
    const auto s = fisheye_calib();
    auto r = stereo_rectify(s);
    REQUIRE(r.has_value());
    CHECK(r->baseline == doctest::Approx(0.0640).epsilon(0.02));
    check_rectified_geometry(s, *r);
  }

  TEST_CASE("alpha 0 leaves no hole; alpha 1 keeps every source pixel") {
    const auto s = euroc_calib();
    rectify_options o;
    o.alpha = 0.0;
    auto r0 = stereo_rectify(s, o);
    REQUIRE(r0.has_value());
    for (int which : {0, 1}) {
      auto t = make_rectify_table(*r0, which == 0 ? s.cam0 : s.cam1, which);
      REQUIRE(t.has_value());
      const double frac = static_cast<double>(t->valid_count()) / (752.0 * 480.0);
      CHECK(frac > 0.999);
    }
    o.alpha = 1.0;
    auto r1 = stereo_rectify(s, o);
    REQUIRE(r1.has_value());
    CHECK(r1->f < r0->f);
    for (int which : {0, 1}) {
      const auto& cam = which == 0 ? s.cam0 : s.cam1;
      for (double u : {0.0, 375.0, 751.0})
        for (double v : {0.0, 240.0, 479.0}) {
          Eigen::Vector2d q = Eigen::Vector2d::Zero();
          REQUIRE(rectify_point(*r1, cam, which, Eigen::Vector2d(u, v), q).ok());
          CHECK(q.x() >= -1.0);
          CHECK(q.x() <= 752.0);
          CHECK(q.y() >= -1.0);
          CHECK(q.y() <= 480.0);
        }
    }
  }

  TEST_CASE("the rectify table samples where the camera model projects") {
    const auto s = euroc_calib();
    auto r = stereo_rectify(s);
    REQUIRE(r.has_value());
    auto t = make_rectify_table(*r, s.cam1, 1);
    REQUIRE(t.has_value());
    // A linear ramp image: the remapped value at rectified pixel (u, v) must equal the ramp at
    // the distorted position of the same ray (within the 1/64 px and 8-bit rounding).
    std::vector<std::uint8_t> ramp(752 * 480);
    for (int y = 0; y < 480; ++y)
      for (int x = 0; x < 752; ++x)
        ramp[static_cast<std::size_t>(y * 752 + x)] = static_cast<std::uint8_t>((x / 3) % 256);
    std::vector<std::uint8_t> out(752 * 480);
    REQUIRE(image::remap(*t, const_gray8_view(ramp.data(), 752, 480), gray8_view(out.data(), 752, 480))
                .ok());
    int checked = 0;
    for (int v = 20; v < 480; v += 37) {
      for (int u = 20; u < 752; u += 41) {
        const Eigen::Vector3d ray((u - r->cx) / r->f, (v - r->cy) / r->f, 1.0);
        Eigen::Vector2d uv = Eigen::Vector2d::Zero();
        REQUIRE(s.cam1.model.project(r->rect1_R_cam1.transpose() * ray, uv).ok());
        if (uv.x() < 0 || uv.x() >= 751 || uv.y() < 0 || uv.y() >= 479) continue;
        const double x0 = std::floor(uv.x());
        if (static_cast<int>(x0) % 3 == 2) continue;  // skip the ramp's steps
        CHECK(std::abs(out[static_cast<std::size_t>(v * 752 + u)] - (static_cast<int>(x0) / 3) % 256) <= 1);
        ++checked;
      }
    }
    CHECK(checked > 100);
  }

  TEST_CASE("real EuRoC stereo (shipped V1_01 mini): matched rows agree after rectification") {
    check_real_pairs(euroc_mini(), 1, "V1_01_easy_mini");
  }

  TEST_CASE("real EuRoC stereo (shared V1_01 micro, every 8th pair)") {
    const std::string mav0 = quadnav_test::shared_data("euroc/V1_01_easy_micro/mav0");
    QUADNAV_REQUIRE_DATA(mav0 + "/cam0/sensor.yaml");
    check_real_pairs(mav0, 8, "V1_01_easy_micro");
  }

  TEST_CASE("bad calibrations are refused") {
    auto s = euroc_calib();
    rectify_options o;
    o.alpha = 1.5;
    CHECK(stereo_rectify(s, o).error() == errc::invalid_argument);
    auto z = s;
    z.cam1_T_cam0.translation().setZero();
    CHECK(stereo_rectify(z).error() == errc::invalid_argument);
    auto vert = s;
    vert.cam1_T_cam0.translation() = Eigen::Vector3d(0.001, -0.1, 0.0);
    CHECK(stereo_rectify(vert).error() == errc::invalid_argument);
    auto bad = s;
    bad.cam0.model.params[0] = -1;
    CHECK(stereo_rectify(bad).error() == errc::invalid_argument);
    auto small = s;
    small.cam1.width = 1;
    CHECK(stereo_rectify(small).error() == errc::bad_size);
    auto r = stereo_rectify(s);
    REQUIRE(r.has_value());
    CHECK(make_rectify_table(*r, s.cam0, 2).error() == errc::invalid_argument);
    // rectify_point allocates nothing.
    quadnav_test::alloc_counter allocs;
    Eigen::Vector2d q = Eigen::Vector2d::Zero();
    CHECK(rectify_point(*r, s.cam0, 0, Eigen::Vector2d(100, 100), q).ok());
    CHECK(allocs.count() == 0);
  }
}
