// quadnav-test: imgcodecs
// quadnav-test: labels=slow
// Quality on real images: graf1 -> graf3 (Oxford affine set, ground-truth homography) against
// cv::ORB with the same parameters, and left-right consistency on real EuRoC stereo frames.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "quadnav/features/opencv.hpp"
#include "quadnav/features/stereo.hpp"
#include "test_support.hpp"

using namespace quadnav;

namespace {

struct scores {
  double repeatability = 0, precision = 0, coverage = 0;
  int matches = 0;
};

cv::Point2d project(const cv::Mat& h, cv::Point2f pf) {
  const cv::Point2d p(static_cast<double>(pf.x), static_cast<double>(pf.y));
  const double x = h.at<double>(0, 0) * p.x + h.at<double>(0, 1) * p.y + h.at<double>(0, 2);
  const double y = h.at<double>(1, 0) * p.x + h.at<double>(1, 1) * p.y + h.at<double>(1, 2);
  const double w = h.at<double>(2, 0) * p.x + h.at<double>(2, 1) * p.y + h.at<double>(2, 2);
  return {x / w, y / w};
}

// Repeatability as Mikolajczyk et al. (IJCV 2005) define it: keypoints of the region the two
// images share (image-1 points that project inside image 2 and image-2 points whose inverse
// projection lies inside image 1), one-to-one correspondences within 3 px (greedy, nearest
// first), divided by the smaller of the two shared counts. One-to-one matters: without it a
// dense cluster of keypoints scores high by having some neighbour near every projection.
// Precision: Lowe ratio test 0.8 on Hamming distances; a match is correct when the projected
// point lies within 5 px of its match.
scores evaluate(const std::vector<cv::KeyPoint>& k1, const cv::Mat& d1,
                const std::vector<cv::KeyPoint>& k2, const cv::Mat& d2, const cv::Mat& h,
                cv::Size size1, cv::Size size2) {
  scores s;
  const cv::Mat hinv = h.inv();
  std::vector<cv::Point2d> p1;
  for (const auto& a : k1) {
    const cv::Point2d p = project(h, a.pt);
    if (p.x >= 0 && p.y >= 0 && p.x < size2.width && p.y < size2.height) p1.push_back(p);
  }
  std::vector<cv::Point2d> p2;
  for (const auto& b : k2) {
    const cv::Point2d q = project(hinv, b.pt);
    if (q.x >= 0 && q.y >= 0 && q.x < size1.width && q.y < size1.height)
      p2.emplace_back(static_cast<double>(b.pt.x), static_cast<double>(b.pt.y));
  }
  struct pair_d {
    double d;
    std::size_t i, j;
  };
  std::vector<pair_d> close;
  for (std::size_t i = 0; i < p1.size(); ++i)
    for (std::size_t j = 0; j < p2.size(); ++j) {
      const double d = std::hypot(p1[i].x - p2[j].x, p1[i].y - p2[j].y);
      if (d <= 3.0) close.push_back({d, i, j});
    }
  std::sort(close.begin(), close.end(), [](const pair_d& a, const pair_d& b) {
    return a.d < b.d || (a.d == b.d && (a.i < b.i || (a.i == b.i && a.j < b.j)));
  });
  std::vector<char> used1(p1.size(), 0), used2(p2.size(), 0);
  int corr = 0;
  for (const auto& c : close) {
    if (used1[c.i] || used2[c.j]) continue;
    used1[c.i] = used2[c.j] = 1;
    ++corr;
  }
  const std::size_t denom = std::min(p1.size(), p2.size());
  s.repeatability = denom ? static_cast<double>(corr) / static_cast<double>(denom) : 0.0;
  cv::BFMatcher bf(cv::NORM_HAMMING);
  std::vector<std::vector<cv::DMatch>> knn;
  bf.knnMatch(d1, d2, knn, 2);
  int good = 0, correct = 0;
  for (const auto& m : knn) {
    if (m.size() < 2 || m[0].distance >= 0.8f * m[1].distance) continue;
    ++good;
    const cv::Point2d p = project(h, k1[static_cast<std::size_t>(m[0].queryIdx)].pt);
    const cv::Point2f q = k2[static_cast<std::size_t>(m[0].trainIdx)].pt;
    if (std::hypot(p.x - static_cast<double>(q.x), p.y - static_cast<double>(q.y)) <= 5.0)
      ++correct;
  }
  s.matches = good;
  s.precision = good ? static_cast<double>(correct) / good : 0.0;
  return s;
}

// Spread: the share of 32x32-pixel cells of the first image that hold at least one keypoint.
double coverage(const std::vector<cv::KeyPoint>& k, cv::Size s) {
  const int gx = (s.width + 31) / 32, gy = (s.height + 31) / 32;
  std::vector<char> occ(static_cast<std::size_t>(gx * gy), 0);
  for (const auto& p : k) {
    const int cx = std::min(gx - 1, static_cast<int>(p.pt.x) / 32);
    const int cy = std::min(gy - 1, static_cast<int>(p.pt.y) / 32);
    occ[static_cast<std::size_t>(cy * gx + cx)] = 1;
  }
  int c = 0;
  for (char o : occ) c += o;
  return static_cast<double>(c) / (gx * gy);
}

// A held-out pair: an opencv-doc photo and its copy under a homography applied here (12 deg
// rotation, 0.85 scale, mild perspective, Gaussian noise of sigma 3 grey levels).
void synthetic_pair(const cv::Mat& a, cv::Mat& b, cv::Mat& h) {
  const double w = a.cols, hh = a.rows;
  const cv::Point2f src[4] = {{0, 0},
                              {static_cast<float>(w), 0},
                              {static_cast<float>(w), static_cast<float>(hh)},
                              {0, static_cast<float>(hh)}};
  cv::Point2f dst[4];
  const double ang = 12.0 * CV_PI / 180.0, sc = 0.85;
  for (int i = 0; i < 4; ++i) {
    const double x = (static_cast<double>(src[i].x) - w / 2.0) * sc;
    const double y = (static_cast<double>(src[i].y) - hh / 2.0) * sc;
    const double persp = 1.0 + (i == 1 || i == 2 ? 0.08 : -0.04);
    dst[i] =
        cv::Point2f(static_cast<float>(w / 2.0 + persp * (x * std::cos(ang) - y * std::sin(ang))),
                    static_cast<float>(hh / 2.0 + persp * (x * std::sin(ang) + y * std::cos(ang))));
  }
  h = cv::getPerspectiveTransform(src, dst);
  cv::warpPerspective(a, b, h, a.size(), cv::INTER_LINEAR, cv::BORDER_CONSTANT);
  cv::Mat noise(b.size(), CV_16S), b16;
  cv::RNG rng(7);
  rng.fill(noise, cv::RNG::NORMAL, 0, 3);
  b.convertTo(b16, CV_16S);
  b16 += noise;
  b16.convertTo(b, CV_8U);
}

template <class Extract>
scores run_pair(const cv::Mat& a, const cv::Mat& b, const cv::Mat& h, Extract&& extract) {
  std::vector<cv::KeyPoint> k1, k2;
  cv::Mat d1, d2;
  extract(a, k1, d1);
  extract(b, k2, d2);
  scores s = evaluate(k1, d1, k2, d2, h, a.size(), b.size());
  s.coverage = coverage(k1, a.size());
  return s;
}

template <class Extract>
scores run_graf(Extract&& extract) {
  const cv::Mat a = cv::imread(quadnav_test::opencv_doc_data("graf1.png"), cv::IMREAD_GRAYSCALE);
  const cv::Mat b = cv::imread(quadnav_test::opencv_doc_data("graf3.png"), cv::IMREAD_GRAYSCALE);
  cv::FileStorage fs(quadnav_test::opencv_doc_data("H1to3p.xml"), cv::FileStorage::READ);
  cv::Mat h;
  fs.getFirstTopLevelNode() >> h;
  REQUIRE(!a.empty());
  REQUIRE(!b.empty());
  REQUIRE(!h.empty());
  return run_pair(a, b, h, extract);
}

// graf1 -> graf3 at one budget n: quadnav's default, three quadtree rules and cv::ORB.
struct graf_row {
  scores ours, quadtree, tree2, slam, cv_fast, cv_harris;
};

graf_row compute_graf_row(int n) {
  graf_row r;
  auto cv_fast = cv::ORB::create(n, 1.2f, 8, 19, 0, 2, cv::ORB::FAST_SCORE, 31, 20);
  auto cv_harris = cv::ORB::create(n, 1.2f, 8, 19, 0, 2, cv::ORB::HARRIS_SCORE, 31, 20);
  r.cv_fast = run_graf([&](const cv::Mat& im, auto& k, auto& d) {
    cv_fast->detectAndCompute(im, cv::noArray(), k, d);
  });
  r.cv_harris = run_graf([&](const cv::Mat& im, auto& k, auto& d) {
    cv_harris->detectAndCompute(im, cv::noArray(), k, d);
  });
  features::orb_params p;
  p.nfeatures = n;
  features::orb_extractor<> ours(p);  // default: ANMS share 0.4 among the strongest 2 budgets
  p.spread_by = features::spread_rule::quadtree;
  features::orb_extractor<> qt(p);  // the quadtree share 0.4
  p.spread = 1.0f;                  // the quadtree alone, oversampled twice
  features::orb_extractor<> tree2(p);
  p.oversample = 1.0f;  // ORB-SLAM2's rule: every quadtree node's strongest FAST corner
  features::orb_extractor<> slam(p);
  std::vector<features::orb_keypoint> kb;
  std::vector<features::orb_descriptor> db;
  auto with = [&](auto& ex) {
    return run_graf([&](const cv::Mat& im, auto& k, auto& d) {
      REQUIRE(features::extract_cv(ex, im, cv::Mat(), k, d, kb, db).ok());
    });
  };
  r.ours = with(ours);
  r.quadtree = with(qt);
  r.tree2 = with(tree2);
  r.slam = with(slam);
  return r;
}

// The rows for n = 1000, 1200, 2000, computed on first use by whichever case asks first.
const graf_row& graf_scores(int n) {
  REQUIRE((n == 1000 || n == 1200 || n == 2000));
  static const graf_row rows[3] = {compute_graf_row(1000), compute_graf_row(1200),
                                   compute_graf_row(2000)};
  return rows[n == 1000 ? 0 : n == 1200 ? 1 : 2];
}

}  // namespace

TEST_SUITE("features.quality") {
  TEST_CASE(
      "graf1 -> graf3: repeatability at least cv::ORB's (n = 1000, 1200, 2000), more spread, above "
      "the quadtree rules") {
    QUADNAV_REQUIRE_DATA(quadnav_test::opencv_doc_data("graf1.png"));
    QUADNAV_REQUIRE_DATA(quadnav_test::opencv_doc_data("H1to3p.xml"));
    for (int n : {1000, 1200, 2000}) {
      const graf_row& g = graf_scores(n);
      const scores &q = g.ours, &o = g.quadtree, &t = g.tree2, &s = g.slam, &cf = g.cv_fast,
                   &ch = g.cv_harris;
      MESSAGE(
          "n=" << n << " repeatability / precision / ratio-test matches / coverage:"
               << "\n  quadnav (ANMS 0.4, pool 2)   " << q.repeatability << " / " << q.precision
               << " / " << q.matches << " / " << q.coverage << "\n  quadtree share 0.4           "
               << o.repeatability << " / " << o.precision << " / " << o.matches << " / "
               << o.coverage << "\n  quadtree, oversample 2       " << t.repeatability << " / "
               << t.precision << " / " << t.matches << " / " << t.coverage
               << "\n  ORB-SLAM rule                " << s.repeatability << " / " << s.precision
               << " / " << s.matches << " / " << s.coverage << "\n  cv::ORB FAST_SCORE           "
               << cf.repeatability << " / " << cf.precision << " / " << cf.matches << " / "
               << cf.coverage << "\n  cv::ORB HARRIS_SCORE         " << ch.repeatability << " / "
               << ch.precision << " / " << ch.matches << " / " << ch.coverage);
      CHECK(q.repeatability >= cf.repeatability);  // the Tests section's item
      CHECK(q.repeatability > o.repeatability);    // better than every quadtree rule
      CHECK(q.repeatability > t.repeatability);
      CHECK(q.repeatability > s.repeatability);
      CHECK(q.precision > s.precision);
      CHECK(q.coverage > cf.coverage);  // and more spread than cv::ORB
    }
  }

  // The default's ratio-test precision reaches cv::ORB's at n = 1200 and stays within one
  // percentage point below it at n = 1000 and 2000. Measured 2026-12-25 (x86-64, GCC 12, OpenCV
  // 4.6, -march=native and baseline builds): n = 1000 0.735 against 0.737 (125 of 170 matches
  // correct against 126 of 171), n = 1200 0.761 against 0.750, n = 2000 0.765 against 0.773.
  // The spread it comes with is what night VO needs (docs/features.md, "the spread that VO
  // tracking needs" and "the default spread rule").
  TEST_CASE(
      "graf1 -> graf3: ratio-test precision at least cv::ORB's at n = 1200, within 0.01 of it at n "
      "= 1000 and 2000") {
    QUADNAV_REQUIRE_DATA(quadnav_test::opencv_doc_data("graf1.png"));
    QUADNAV_REQUIRE_DATA(quadnav_test::opencv_doc_data("H1to3p.xml"));
    for (int n : {1000, 1200, 2000}) {
      const graf_row& g = graf_scores(n);
      MESSAGE("n=" << n << " precision: quadnav " << g.ours.precision << " (" << g.ours.matches
                   << " ratio-test matches), cv::ORB " << g.cv_fast.precision << " ("
                   << g.cv_fast.matches << ")");
      if (n == 1200)
        CHECK(g.ours.precision >= g.cv_fast.precision);
      else
        CHECK(g.ours.precision >= g.cv_fast.precision - 0.01);
    }
  }

  // Why the quadtree share trailed cv::ORB (docs/features.md): not the detection. Ranked by the
  // FAST score alone (spread -> 0: one quadtree node, the rest by score), quadnav's pyramid, FAST
  // and non-maximum suppression give cv::ORB's repeatability on graf; the quadtree's gap was the
  // price of its spread.
  TEST_CASE(
      "graf1 -> graf3: selection by score alone repeats like cv::ORB (the detection is not the "
      "gap)") {
    QUADNAV_REQUIRE_DATA(quadnav_test::opencv_doc_data("graf1.png"));
    QUADNAV_REQUIRE_DATA(quadnav_test::opencv_doc_data("H1to3p.xml"));
    for (int n : {1000, 2000}) {
      auto cv_fast = cv::ORB::create(n, 1.2f, 8, 19, 0, 2, cv::ORB::FAST_SCORE, 31, 20);
      const scores cf = run_graf([&](const cv::Mat& im, auto& k, auto& d) {
        cv_fast->detectAndCompute(im, cv::noArray(), k, d);
      });
      features::orb_params p;
      p.nfeatures = n;
      p.spread_by = features::spread_rule::quadtree;
      p.spread = 0.001f;
      features::orb_extractor<> by_score(p);
      std::vector<features::orb_keypoint> kb;
      std::vector<features::orb_descriptor> db;
      const scores q = run_graf([&](const cv::Mat& im, auto& k, auto& d) {
        REQUIRE(features::extract_cv(by_score, im, cv::Mat(), k, d, kb, db).ok());
      });
      MESSAGE("n=" << n << " by score alone: repeatability " << q.repeatability << " (cv::ORB "
                   << cf.repeatability << "), precision " << q.precision << " (" << cf.precision
                   << "), coverage " << q.coverage << " (" << cf.coverage << ")");
      CHECK(std::fabs(q.repeatability - cf.repeatability) <= 0.01);
      CHECK(std::fabs(q.coverage - cf.coverage) <= 0.02);
    }
  }

  TEST_CASE(
      "held-out pairs (photos under a homography applied here): the default beats the quadtree "
      "rules") {
    QUADNAV_REQUIRE_DATA(quadnav_test::opencv_doc_data("building.jpg"));
    double rq = 0, ro = 0, rt = 0, rs = 0, rc = 0, cq = 0, ct = 0, cc = 0, pq = 0, pc = 0;
    int pairs = 0;
    for (const char* name : {"building.jpg", "home.jpg", "board.jpg", "baboon.jpg"}) {
      const cv::Mat a = cv::imread(quadnav_test::opencv_doc_data(name), cv::IMREAD_GRAYSCALE);
      REQUIRE(!a.empty());
      cv::Mat b, h;
      synthetic_pair(a, b, h);
      auto cv_fast = cv::ORB::create(1000, 1.2f, 8, 19, 0, 2, cv::ORB::FAST_SCORE, 31, 20);
      features::orb_params p;
      features::orb_extractor<> ours(p);
      p.spread_by = features::spread_rule::quadtree;
      features::orb_extractor<> qt(p);  // the quadtree share 0.4
      p.spread = 1.0f;
      features::orb_extractor<> tree2(p);
      p.oversample = 1.0f;
      features::orb_extractor<> slam(p);
      std::vector<features::orb_keypoint> kb;
      std::vector<features::orb_descriptor> db;
      auto with = [&](auto& ex) {
        return run_pair(a, b, h, [&](const cv::Mat& im, auto& k, auto& d) {
          REQUIRE(features::extract_cv(ex, im, cv::Mat(), k, d, kb, db).ok());
        });
      };
      const scores q = with(ours), o = with(qt), t = with(tree2), s = with(slam);
      const scores c = run_pair(a, b, h, [&](const cv::Mat& im, auto& k, auto& d) {
        cv_fast->detectAndCompute(im, cv::noArray(), k, d);
      });
      MESSAGE(std::string(name) << " repeatability / precision / coverage: quadnav "
                                << q.repeatability << " / " << q.precision << " / " << q.coverage
                                << ", quadtree 0.4 " << o.repeatability << " / " << o.precision
                                << " / " << o.coverage << ", quadtree x2 " << t.repeatability
                                << " / " << t.precision << " / " << t.coverage << ", ORB-SLAM rule "
                                << s.repeatability << " / " << s.precision << " / " << s.coverage
                                << ", cv::ORB " << c.repeatability << " / " << c.precision << " / "
                                << c.coverage);
      rq += q.repeatability;
      ro += o.repeatability;
      rt += t.repeatability;
      rs += s.repeatability;
      rc += c.repeatability;
      cq += q.coverage;
      ct += t.coverage;
      cc += c.coverage;
      pq += q.precision;
      pc += c.precision;
      ++pairs;
    }
    MESSAGE("mean repeatability: quadnav "
            << rq / pairs << ", quadtree 0.4 " << ro / pairs << ", quadtree x2 " << rt / pairs
            << ", ORB-SLAM rule " << rs / pairs << ", cv::ORB " << rc / pairs
            << "; mean coverage: " << cq / pairs << ", " << ct / pairs << ", cv::ORB " << cc / pairs
            << "; mean precision: " << pq / pairs << ", cv::ORB " << pc / pairs);
    CHECK(rq > ro);  // more repeatable than the quadtree rules ...
    CHECK(rq > rt);
    CHECK(rq > rs);
    CHECK(cq > cc);  // ... with more spread than cv::ORB
  }

  // ANMS as the spreading rule (orb_params::spread_by = anms, Brown et al. CVPR 2005), with the
  // setting pre-registered on graf + the dev photos (share 0.4, c_robust 1, all corners;
  // docs/features.md). The default keeps the share and c_robust and restricts ANMS to the
  // strongest two budgets (faster, more repeatable).
  TEST_CASE(
      "ANMS spread rule: on graf and the photo pairs it repeats better than the quadtree spread at "
      "more coverage") {
    QUADNAV_REQUIRE_DATA(quadnav_test::opencv_doc_data("graf1.png"));
    QUADNAV_REQUIRE_DATA(quadnav_test::opencv_doc_data("H1to3p.xml"));
    QUADNAV_REQUIRE_DATA(quadnav_test::opencv_doc_data("building.jpg"));
    std::vector<features::orb_keypoint> kb;
    std::vector<features::orb_descriptor> db;
    for (int n : {1000, 2000}) {
      auto cv_fast = cv::ORB::create(n, 1.2f, 8, 19, 0, 2, cv::ORB::FAST_SCORE, 31, 20);
      const scores cf = run_graf([&](const cv::Mat& im, auto& k, auto& d) {
        cv_fast->detectAndCompute(im, cv::noArray(), k, d);
      });
      features::orb_params p;
      p.nfeatures = n;
      p.spread_by = features::spread_rule::quadtree;
      features::orb_extractor<> tree(p);  // the quadtree share 0.4
      p.spread_by = features::spread_rule::anms;
      p.anms_pool = 0.0f;  // ANMS among all corners
      features::orb_extractor<> anms(p);
      auto with = [&](auto& ex) {
        return run_graf([&](const cv::Mat& im, auto& k, auto& d) {
          REQUIRE(features::extract_cv(ex, im, cv::Mat(), k, d, kb, db).ok());
        });
      };
      const scores t = with(tree), a = with(anms);
      MESSAGE("n=" << n << " graf repeatability / precision / coverage: ANMS " << a.repeatability
                   << " / " << a.precision << " / " << a.coverage << ", quadtree spread "
                   << t.repeatability << " / " << t.precision << " / " << t.coverage << ", cv::ORB "
                   << cf.repeatability << " / " << cf.precision << " / " << cf.coverage);
      CHECK(a.repeatability > t.repeatability);
      CHECK(a.coverage >= t.coverage);
      CHECK(a.coverage > cf.coverage);
      if (n == 1000) {  // the SLAM setting: at least cv::ORB's repeatability and precision
        CHECK(a.repeatability >= cf.repeatability);
        CHECK(a.precision >= cf.precision);
      }
    }
    double ra = 0, rt = 0, ca = 0, ct = 0;
    int pairs = 0;
    for (const char* name : {"building.jpg", "home.jpg", "board.jpg", "baboon.jpg"}) {
      const cv::Mat im = cv::imread(quadnav_test::opencv_doc_data(name), cv::IMREAD_GRAYSCALE);
      REQUIRE(!im.empty());
      cv::Mat b, h;
      synthetic_pair(im, b, h);
      features::orb_params p;
      p.spread_by = features::spread_rule::quadtree;
      features::orb_extractor<> tree(p);
      p.spread_by = features::spread_rule::anms;
      p.anms_pool = 0.0f;
      features::orb_extractor<> anms(p);
      auto with = [&](auto& ex) {
        return run_pair(im, b, h, [&](const cv::Mat& x, auto& k, auto& d) {
          REQUIRE(features::extract_cv(ex, x, cv::Mat(), k, d, kb, db).ok());
        });
      };
      const scores t = with(tree), a = with(anms);
      ra += a.repeatability;
      rt += t.repeatability;
      ca += a.coverage;
      ct += t.coverage;
      ++pairs;
    }
    MESSAGE("photo pairs, mean repeatability / coverage: ANMS "
            << ra / pairs << " / " << ca / pairs << ", quadtree spread " << rt / pairs << " / "
            << ct / pairs);
    CHECK(ra > rt);
    CHECK(ca > ct);
  }

  TEST_CASE("EuRoC stereo: left-right matches mostly along rows") {
    const std::string dir = quadnav_test::test_data("euroc/V1_01_easy_mini/mav0/");
    const std::string name = "1403715274312143104.png";
    const cv::Mat l = cv::imread(dir + "cam0/data/" + name, cv::IMREAD_GRAYSCALE);
    const cv::Mat r = cv::imread(dir + "cam1/data/" + name, cv::IMREAD_GRAYSCALE);
    REQUIRE(!l.empty());
    REQUIRE(!r.empty());
    features::stereo_orb_extractor<> stereo;
    auto view = [](const cv::Mat& m) {
      return const_gray8_view(m.data, m.cols, m.rows, static_cast<std::ptrdiff_t>(m.step));
    };
    REQUIRE(stereo.extract(view(l), view(r)).ok());
    const auto& o = stereo.outputs();
    CHECK(o.left_count > 900);
    CHECK(o.right_count > 900);
    // Zero allocations for the next pair.
    quadnav_test::alloc_counter allocs;
    REQUIRE(stereo.extract(view(l), view(r)).ok());
    CHECK(allocs.count() == 0);
    cv::Mat dl(static_cast<int>(o.left_count), 32, CV_8U,
               const_cast<features::orb_descriptor*>(o.left_descriptors.data()));
    cv::Mat dr(static_cast<int>(o.right_count), 32, CV_8U,
               const_cast<features::orb_descriptor*>(o.right_descriptors.data()));
    cv::BFMatcher bf(cv::NORM_HAMMING, true);
    std::vector<cv::DMatch> m;
    bf.match(dl, dr, m);
    // EuRoC's pair is not rectified: rows are offset by about a dozen pixels (measured here as the
    // median vertical offset). A match is consistent when its vertical offset is within 4 px of
    // the median and its disparity is in [-4, 120] px (the right point lies left of the left one).
    std::vector<const cv::DMatch*> kept;
    std::vector<float> dys;
    for (const auto& x : m) {
      if (x.distance > 50) continue;
      kept.push_back(&x);
      dys.push_back(o.left_keypoints[static_cast<std::size_t>(x.queryIdx)].y -
                    o.right_keypoints[static_cast<std::size_t>(x.trainIdx)].y);
    }
    REQUIRE(!dys.empty());
    std::vector<float> sorted = dys;
    std::nth_element(sorted.begin(),
                     sorted.begin() + static_cast<std::ptrdiff_t>(sorted.size() / 2), sorted.end());
    const float median_dy = sorted[sorted.size() / 2];
    const int strong = static_cast<int>(kept.size());
    int on_row = 0;
    for (std::size_t i = 0; i < kept.size(); ++i) {
      const auto& a = o.left_keypoints[static_cast<std::size_t>(kept[i]->queryIdx)];
      const auto& b = o.right_keypoints[static_cast<std::size_t>(kept[i]->trainIdx)];
      const float disparity = a.x - b.x;
      on_row += std::fabs(dys[i] - median_dy) <= 4.0f && disparity >= -4.0f && disparity <= 120.0f
                    ? 1
                    : 0;
    }
    MESSAGE("median vertical offset: " << median_dy << " px");
    MESSAGE("cross-checked matches (Hamming <= 50): " << strong << ", on rows: " << on_row);
    CHECK(strong > 150);
    CHECK(on_row >= 0.7 * strong);
  }
}
