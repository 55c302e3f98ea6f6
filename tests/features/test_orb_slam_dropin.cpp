// quadnav-test: imgcodecs
// The ORB-SLAM2 / ORB-SLAM3 drop-in (features/opencv.hpp, `features::ORBextractor`): ORB-SLAM's
// scale tables, by default the keypoints and descriptors of quadnav's own extractor run with
// ORB-SLAM's spread rule (and ORB-SLAM's whole-number sizes), quadnav's spread on request,
// ORB-SLAM3's lapping-area split, the published pyramid, and bad input that clears the outputs.
#include <doctest/doctest.h>

#include <array>
#include <cmath>
#include <cstring>
#include <set>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "quadnav/features/opencv.hpp"
#include "quadnav/image/agc.hpp"
#include "test_support.hpp"

using namespace quadnav;

namespace {

cv::Mat euroc_frame(const char* name = "1403715274312143104.png") {
  return cv::imread(
      quadnav_test::test_data(std::string("euroc/V1_01_easy_mini/mav0/cam0/data/") + name),
      cv::IMREAD_GRAYSCALE);
}

/// ORB-SLAM's EuRoC settings through the native API; `orbslam_rule`: its spread rule too.
features::orb_params euroc_params(bool orbslam_rule) {
  features::orb_params p;
  p.nfeatures = 1000;
  p.scale_factor = 1.2f;
  p.nlevels = 8;
  p.ini_threshold = 20;
  p.min_threshold = 7;
  if (orbslam_rule) {
    p.spread_by = features::spread_rule::quadtree;
    p.spread = 1.0f;
    p.oversample = 1.0f;
  }
  return p;
}

/// The native extractor's output through extract_cv, with sizes as ORB-SLAM stores them
/// (int(31 * scale^octave), the scales from the drop-in's table).
void native_cv(const features::orb_params& p, const cv::Mat& im, const std::vector<float>& scales,
               std::vector<cv::KeyPoint>& k, cv::Mat& d) {
  features::orb_extractor<> own(p);
  std::vector<features::orb_keypoint> kb;
  std::vector<features::orb_descriptor> db;
  REQUIRE(features::extract_cv(own, im, cv::Mat(), k, d, kb, db).ok());
  for (auto& kp : k)
    kp.size =
        static_cast<float>(static_cast<int>(31.0f * scales[static_cast<std::size_t>(kp.octave)]));
}

/// The share of the 16x16-pixel cells of a `w` x `h` frame that hold at least one keypoint.
double coverage(const std::vector<cv::KeyPoint>& k, int w, int h) {
  std::set<int> cells;
  const int cols = (w + 15) / 16, rows = (h + 15) / 16;
  for (const auto& kp : k)
    cells.insert(static_cast<int>(kp.pt.y) / 16 * cols + static_cast<int>(kp.pt.x) / 16);
  return static_cast<double>(cells.size()) / static_cast<double>(cols * rows);
}

std::array<int, 8> per_level(const std::vector<cv::KeyPoint>& k) {
  std::array<int, 8> n{};
  for (const auto& kp : k) ++n[static_cast<std::size_t>(kp.octave)];
  return n;
}

bool same_keypoint(const cv::KeyPoint& a, const cv::KeyPoint& b) {
  return a.pt.x == b.pt.x && a.pt.y == b.pt.y && a.octave == b.octave && a.angle == b.angle &&
         a.response == b.response && a.size == b.size;
}

bool same_row(const cv::Mat& a, int i, const cv::Mat& b, int j) {
  return std::memcmp(a.ptr(i), b.ptr(j), 32) == 0;
}

/// Keypoints (or their descriptor rows) that differ between two outputs of the same length.
int differences(const std::vector<cv::KeyPoint>& k1, const cv::Mat& d1,
                const std::vector<cv::KeyPoint>& k2, const cv::Mat& d2) {
  int n = 0;
  for (std::size_t i = 0; i < k1.size(); ++i)
    n +=
        !same_keypoint(k1[i], k2[i]) || !same_row(d1, static_cast<int>(i), d2, static_cast<int>(i));
  return n;
}

/// The drop-in as ORB-SLAM constructs it (1000 features, 8 levels of 1.2, FAST 20 / 7), after an
/// ORB-SLAM2 call on a shipped EuRoC frame.
struct first_frame {
  cv::Mat im = euroc_frame();
  features::ORBextractor<> ex{1000, 1.2f, 8, 20, 7};
  std::vector<cv::KeyPoint> k;
  cv::Mat d;
  first_frame() {
    if (!im.empty()) ex(im, cv::Mat(), k, d);
  }
  bool ok() const { return !im.empty() && ex.last_status().ok(); }
  std::vector<features::orb_keypoint> kb_;
  std::vector<features::orb_descriptor> db_;
};

}  // namespace

TEST_SUITE("features.orbslam_dropin") {
  TEST_CASE("scale tables as ORB-SLAM builds them") {
    features::ORBextractor<> ex(1000, 1.2f, 8, 20, 7);
    CHECK(ex.GetLevels() == 8);
    CHECK(ex.GetScaleFactor() == 1.2f);
    const auto s = ex.GetScaleFactors(), is = ex.GetInverseScaleFactors();
    const auto s2 = ex.GetScaleSigmaSquares(), is2 = ex.GetInverseScaleSigmaSquares();
    REQUIRE(s.size() == 8);
    REQUIRE(is.size() == 8);
    REQUIRE(s2.size() == 8);
    REQUIRE(is2.size() == 8);
    CHECK(ex.mvImagePyramid.size() == 8);
    CHECK(s[0] == 1.0f);
    for (std::size_t l = 0; l < 8; ++l) {
      // ORB-SLAM multiplies level by level in float; within float rounding of 1.2^l.
      CHECK(static_cast<double>(s[l]) ==
            doctest::Approx(std::pow(1.2, static_cast<double>(l))).epsilon(1e-6));
      if (l > 0) CHECK(s[l] == s[l - 1] * 1.2f);
      CHECK(s2[l] == s[l] * s[l]);
      CHECK(is[l] == 1.0f / s[l]);
      CHECK(is2[l] == 1.0f / s2[l]);
    }
  }

  TEST_CASE_FIXTURE(first_frame,
                    "ORB-SLAM2 call: the extractor's own keypoints and descriptors under "
                    "ORB-SLAM's rule, and its pyramid") {
    REQUIRE(ok());
    CHECK(ex.spread() == features::dropin_spread::orbslam);
    // ORB-SLAM's rule keeps one keypoint per quadtree node: the budget, give or take the last
    // split's overshoot (at most 3 a level) and the levels with fewer corners than their budget.
    CHECK(k.size() >= 900);
    CHECK(k.size() <= 1000 + 3 * 8);
    REQUIRE(d.rows == static_cast<int>(k.size()));
    CHECK(d.cols == 32);
    CHECK(d.type() == CV_8U);

    // Sizes as ORB-SLAM2/3 store them: PATCH_SIZE * mvScaleFactor[level] truncated to an int.
    const int sizes[8] = {31, 37, 44, 53, 64, 77, 92, 111};
    int wrong_size = 0;
    for (const auto& kp : k) wrong_size += kp.size != static_cast<float>(sizes[kp.octave]);
    CHECK(wrong_size == 0);

    // The same settings and rule through the native API.
    const features::orb_params p = euroc_params(true);
    features::orb_extractor<> own(p);
    std::vector<cv::KeyPoint> k2;
    cv::Mat d2;
    native_cv(p, im, ex.GetScaleFactors(), k2, d2);
    REQUIRE(k2.size() == k.size());
    CHECK(differences(k, d, k2, d2) == 0);
    REQUIRE(features::extract_cv(own, im, cv::Mat(), k2, d2, kb_, db_).ok());  // for its levels

    // mvImagePyramid: level 0 is the frame itself (no enhancement), every level the size of
    // the extractor's, and levels shrink by the scale factor.
    REQUIRE(ex.mvImagePyramid.size() == 8);
    CHECK(cv::norm(ex.mvImagePyramid[0], im, cv::NORM_INF) == 0.0);
    for (int l = 0; l < 8; ++l) {
      const cv::Mat& m = ex.mvImagePyramid[static_cast<std::size_t>(l)];
      CHECK(m.type() == CV_8UC1);
      CHECK(m.cols == own.level(l).width());
      CHECK(m.rows == own.level(l).height());
      CHECK(std::abs(m.cols - im.cols / std::pow(1.2, l)) <= 1.0);
      CHECK(
          cv::norm(m,
                   cv::Mat(m.rows, m.cols, CV_8UC1, const_cast<std::uint8_t*>(own.level(l).data()),
                           static_cast<std::size_t>(own.level(l).stride())),
                   cv::NORM_INF) == 0.0);
    }
  }

  TEST_CASE_FIXTURE(first_frame,
                    "ORB-SLAM3 call: keypoints in the lapping area go to the end, the others' "
                    "count is returned") {
    REQUIRE(ok());
    const std::vector<cv::KeyPoint> all = k;  // the ORB-SLAM2 call's output
    const cv::Mat all_d = d.clone();

    std::vector<int> lapping = {300, 450};
    const int mono = ex(im, cv::Mat(), k, d, lapping);
    REQUIRE(ex.last_status().ok());
    REQUIRE(k.size() == all.size());
    REQUIRE(d.rows == all_d.rows);
    int inside = 0;
    for (const auto& kp : all) inside += kp.pt.x >= 300.f && kp.pt.x <= 450.f;
    REQUIRE(inside > 0);
    CHECK(mono == static_cast<int>(all.size()) - inside);
    // The others first, in the extractor's order; the lapping ones after them, reversed (ORB-SLAM3
    // fills them from the back). Each descriptor row moved with its keypoint.
    int front = 0, back = static_cast<int>(all.size()) - 1, wrong = 0;
    for (std::size_t i = 0; i < all.size(); ++i) {
      const bool in = all[i].pt.x >= 300.f && all[i].pt.x <= 450.f;
      const int j = in ? back-- : front++;
      wrong += !same_keypoint(all[i], k[static_cast<std::size_t>(j)]) ||
               !same_row(all_d, static_cast<int>(i), d, j);
    }
    CHECK(wrong == 0);

    // An area no keypoint falls in ([-1, -1]) keeps the order of the ORB-SLAM2 call.
    std::vector<int> none = {-1, -1};
    CHECK(ex(im, cv::Mat(), k, d, none) == static_cast<int>(all.size()));
    int moved = 0;
    for (std::size_t i = 0; i < all.size(); ++i) moved += !same_keypoint(all[i], k[i]);
    CHECK(moved == 0);
  }

  TEST_CASE(
      "default drop-in on the shipped EuRoC frames: coverage and per-level counts of ORB-SLAM's "
      "rule") {
    const char* names[] = {"1403715274312143104.png", "1403715274612143104.png",
                           "1403715275062142976.png"};
    features::ORBextractor<> ex(1000, 1.2f, 8, 20, 7);
    for (const char* name : names) {
      CAPTURE(name);
      const cv::Mat im = euroc_frame(name);
      REQUIRE(!im.empty());
      std::vector<cv::KeyPoint> k, k2;
      cv::Mat d, d2;
      ex(im, cv::Mat(), k, d);
      REQUIRE(ex.last_status().ok());
      native_cv(euroc_params(true), im, ex.GetScaleFactors(), k2, d2);
      const double c = coverage(k, im.cols, im.rows), c2 = coverage(k2, im.cols, im.rows);
      MESSAGE(k.size() << " keypoints; coverage of 16-px cells: drop-in " << c
                       << ", native with ORB-SLAM's rule " << c2);
      CHECK(c > 0.2);
      CHECK(std::abs(c - c2) <= 0.1 * c2);
      CHECK(per_level(k) == per_level(k2));
    }
  }

  TEST_CASE(
      "dropin_spread::quadnav selects quadnav's spread (ANMS share): the native default's output") {
    const cv::Mat im = euroc_frame();
    REQUIRE(!im.empty());
    features::ORBextractor<> ex(1000, 1.2f, 8, 20, 7, features::dropin_spread::quadnav);
    CHECK(ex.spread() == features::dropin_spread::quadnav);
    std::vector<cv::KeyPoint> k, k2;
    cv::Mat d, d2;
    ex(im, cv::Mat(), k, d);
    REQUIRE(ex.last_status().ok());
    CHECK(k.size() == 1000);  // ANMS plus the strongest remaining corners fill every budget
    const features::orb_params p = euroc_params(false);
    CHECK(p.spread_by == features::spread_rule::anms);
    native_cv(p, im, ex.GetScaleFactors(), k2, d2);
    REQUIRE(k2.size() == k.size());
    CHECK(differences(k, d, k2, d2) == 0);
    // and not ORB-SLAM's rule's output
    features::ORBextractor<> def(1000, 1.2f, 8, 20, 7);
    std::vector<cv::KeyPoint> k3;
    cv::Mat d3;
    def(im, cv::Mat(), k3, d3);
    REQUIRE(def.last_status().ok());
    CHECK((k3.size() != k.size() || differences(k, d, k3, d3) > 100));
  }

  TEST_CASE("with AGC as the enhancement policy, level 0 of the pyramid is the enhanced frame") {
    const cv::Mat im = euroc_frame();
    REQUIRE(!im.empty());
    const cv::Mat dark = im / 8;  // mean well under the dim gate, so AGC applies
    features::ORBextractor<image::truncated_agc> ex(1000, 1.2f, 8, 20, 7);
    std::vector<cv::KeyPoint> k;
    cv::Mat d;
    ex(dark, cv::Mat(), k, d);
    REQUIRE(ex.last_status().ok());
    CHECK(ex.extractor().enhancement().report().applied);
    cv::Mat enhanced(dark.size(), CV_8UC1);
    image::truncated_agc agc;
    REQUIRE(agc.apply(const_gray8_view(dark.data, dark.cols, dark.rows,
                                       static_cast<std::ptrdiff_t>(dark.step)),
                      gray8_view(enhanced.data, enhanced.cols, enhanced.rows,
                                 static_cast<std::ptrdiff_t>(enhanced.step)))
                .ok());
    CHECK(cv::norm(ex.mvImagePyramid[0], enhanced, cv::NORM_INF) == 0.0);
  }

  TEST_CASE_FIXTURE(first_frame,
                    "bad input clears the outputs and says why; the next good frame works") {
    REQUIRE(ok());
    const std::vector<cv::KeyPoint> good_k = k;
    const cv::Mat good_d = d.clone();

    auto check_refused = [&](const cv::Mat& image, const cv::Mat& mask, errc code) {
      std::vector<cv::KeyPoint> out_k(3);
      cv::Mat out_d(3, 32, CV_8U, cv::Scalar(1));
      ex(image, mask, out_k, out_d);
      CHECK(ex.last_status().code() == code);
      CHECK(out_k.empty());
      CHECK(out_d.empty());
      for (const auto& m : ex.mvImagePyramid) CHECK(m.empty());
      std::vector<int> lapping = {0, 100};
      out_k.resize(3);
      CHECK(ex(image, mask, out_k, out_d, lapping) == 0);
      CHECK(ex.last_status().code() == code);
      CHECK(out_k.empty());
    };
    check_refused(cv::Mat(), cv::Mat(), errc::empty_input);
    cv::Mat colour;
    cv::merge(std::vector<cv::Mat>{im, im, im}, colour);
    check_refused(colour, cv::Mat(), errc::unsupported_format);
    cv::Mat wide;
    im.convertTo(wide, CV_16U);
    check_refused(wide, cv::Mat(), errc::unsupported_format);
    check_refused(im(cv::Rect(0, 0, 40, 30)).clone(), cv::Mat(),
                  errc::bad_size);  // too small for 8 levels
    check_refused(im, cv::Mat(10, 10, CV_8UC1, cv::Scalar(255)),
                  errc::bad_size);  // mask of another size
    check_refused(im, cv::Mat(im.rows, im.cols, CV_32F, cv::Scalar(1)), errc::unsupported_format);

    // ORB-SLAM3's lapping area needs two values.
    std::vector<int> one = {5};
    CHECK(ex(im, cv::Mat(), k, d, one) == 0);
    CHECK(ex.last_status().code() == errc::invalid_argument);
    CHECK(k.empty());

    // Nothing was kept from the refusals: the same frame gives the same output again.
    ex(im, cv::Mat(), k, d);
    REQUIRE(ex.last_status().ok());
    REQUIRE(k.size() == good_k.size());
    CHECK(differences(k, d, good_k, good_d) == 0);
  }

  TEST_CASE("invalid constructor values: empty tables and every call refused, no crash") {
    const cv::Mat im = euroc_frame();
    REQUIRE(!im.empty());
    struct bad {
      int n;
      float scale;
      int levels, ini, min;
    };
    for (const bad& b :
         {bad{1000, 1.2f, 0, 20, 7}, bad{1000, 1.2f, -3, 20, 7}, bad{1000, 1.2f, 40, 20, 7},
          bad{-5, 1.2f, 8, 20, 7}, bad{1000, 0.5f, 8, 20, 7}, bad{1000, 1.2f, 8, 7, 20}}) {
      features::ORBextractor<> ex(b.n, b.scale, b.levels, b.ini, b.min);
      CHECK(ex.GetScaleFactors().empty());
      CHECK(ex.GetInverseScaleSigmaSquares().empty());
      CHECK(ex.mvImagePyramid.empty());
      std::vector<cv::KeyPoint> k(2);
      cv::Mat d;
      ex(im, cv::Mat(), k, d);
      CHECK(ex.last_status().code() == errc::invalid_argument);
      CHECK(k.empty());
      std::vector<int> lapping = {0, 100};
      CHECK(ex(im, cv::Mat(), k, d, lapping) == 0);
      CHECK(ex.last_status().code() == errc::invalid_argument);
    }
  }
}
