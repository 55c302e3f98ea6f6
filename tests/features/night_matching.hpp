// Matching quality of quadnav's ORB extractor on night pairs, with and without an enhancement.
//
// Used by tests/features/test_orb_night.cpp (which asserts on it) and by `quadnav night`
// (examples/desktop/cmd_night.cpp), which reports it for any folder of night photos. Not part
// of the library: it needs OpenCV imgproc (warp) and the brute-force matcher.
//
// The matcher is the plain one of test_orb_quality.cpp: every keypoint of the first image
// takes its nearest neighbour in the second by Hamming distance and keeps it when the ratio to
// the second-nearest is below 0.8 (Lowe's test). A match is correct when the ground-truth
// homography puts the first keypoint within `tolerance_px` (5) of the second.
//
// Two figures come out of one pair:
// - at_ratio(0.8): matches, correct matches and their share (the precision);
// - precision_at_correct(k): the precision of the matches ranked by their ratio (best first),
//   cut where k of them are correct. Comparing two extractors at the same k compares their
//   precision at equal recall (Mikolajczyk and Schmid, PAMI 2005, use the same recall /
//   1-precision view); at a fixed ratio the one with more candidate matches is penalised for
//   reaching further down its ranking.
// compare_at_recall() gives both directions: each extractor's precision at the other's
// ratio-test recall; pool_into() merges pairs (e.g. a photo under view_sweep()) into one ranking.
#pragma once

#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <utility>
#include <vector>

#include "quadnav/features/opencv.hpp"

namespace quadnav_eval {

/// Every nearest-neighbour match of one pair: (ratio best / second best, correct), best first.
struct match_ranking {
  std::vector<std::pair<float, bool>> by_ratio;
  int keypoints_first = 0;
  int keypoints_second = 0;
};

struct match_count {
  int matches = 0;
  int correct = 0;
  double precision() const { return matches > 0 ? static_cast<double>(correct) / matches : 0.0; }
};

inline cv::Point2d apply_homography(const cv::Mat& h, cv::Point2f pf) {
  const double x = static_cast<double>(pf.x), y = static_cast<double>(pf.y);
  const double u = h.at<double>(0, 0) * x + h.at<double>(0, 1) * y + h.at<double>(0, 2);
  const double v = h.at<double>(1, 0) * x + h.at<double>(1, 1) * y + h.at<double>(1, 2);
  const double w = h.at<double>(2, 0) * x + h.at<double>(2, 1) * y + h.at<double>(2, 2);
  return {u / w, v / w};
}

/// Extracts both images with `orb` and ranks the nearest-neighbour matches of a -> b. The
/// extractor's error when an extraction fails (the ranking is then empty).
template <class Extractor>
quadnav::status rank_matches(Extractor& orb, const cv::Mat& a, const cv::Mat& b, const cv::Mat& h,
                             match_ranking& out, double tolerance_px = 5.0) {
  out = match_ranking{};
  std::vector<cv::KeyPoint> k1, k2;
  cv::Mat d1, d2;
  std::vector<quadnav::features::orb_keypoint> kb;
  std::vector<quadnav::features::orb_descriptor> db;
  QUADNAV_TRY(quadnav::features::extract_cv(orb, a, cv::Mat(), k1, d1, kb, db));
  QUADNAV_TRY(quadnav::features::extract_cv(orb, b, cv::Mat(), k2, d2, kb, db));
  out.keypoints_first = static_cast<int>(k1.size());
  out.keypoints_second = static_cast<int>(k2.size());
  if (d1.empty() || d2.rows < 2) return quadnav::status::success();
  cv::BFMatcher bf(cv::NORM_HAMMING);
  std::vector<std::vector<cv::DMatch>> knn;
  bf.knnMatch(d1, d2, knn, 2);
  for (const auto& m : knn) {
    if (m.size() < 2) continue;
    const float ratio = m[1].distance > 0.f ? m[0].distance / m[1].distance : 1.f;
    const cv::Point2d p = apply_homography(h, k1[static_cast<std::size_t>(m[0].queryIdx)].pt);
    const cv::Point2f q = k2[static_cast<std::size_t>(m[0].trainIdx)].pt;
    const bool correct =
        std::hypot(p.x - static_cast<double>(q.x), p.y - static_cast<double>(q.y)) <= tolerance_px;
    out.by_ratio.emplace_back(ratio, correct);
  }
  // Ties in the ratio keep the query order (stable), so the ranking is deterministic.
  std::stable_sort(out.by_ratio.begin(), out.by_ratio.end(),
                   [](const auto& x, const auto& y) { return x.first < y.first; });
  return quadnav::status::success();
}

/// The matches that pass the ratio test `ratio < max_ratio`.
inline match_count at_ratio(const match_ranking& r, float max_ratio = 0.8f) {
  match_count c;
  for (const auto& m : r.by_ratio) {
    if (!(m.first < max_ratio)) break;
    ++c.matches;
    c.correct += m.second ? 1 : 0;
  }
  return c;
}

/// How many best-ranked matches it takes to hold `correct` correct ones (-1: the ranking never
/// holds that many; 0 asked: 0).
inline int matches_for_correct(const match_ranking& r, int correct) {
  if (correct <= 0) return 0;
  int seen = 0, good = 0;
  for (const auto& m : r.by_ratio) {
    ++seen;
    if (m.second && ++good == correct) return seen;
  }
  return -1;
}

/// The precision of the best-ranked matches cut at `correct` correct ones (NaN when the
/// ranking never holds that many; 1 when 0 are asked).
inline double precision_at_correct(const match_ranking& r, int correct) {
  const int n = matches_for_correct(r, correct);
  if (n < 0) return std::numeric_limits<double>::quiet_NaN();
  return n == 0 ? 1.0 : static_cast<double>(correct) / n;
}

/// A view change about the image centre: rotation (degrees, counter-clockwise) and scale.
struct view_change {
  double degrees = 10.0;
  double scale = 0.9;
};

/// The view changes one night photo is matched under in the sweep: rotations of 0, 10, 20, 30
/// and 45 degrees by scales of 1, 0.9 and 0.75, the identity left out (14 pairs). Fixed before
/// it was first run, as a wider sample than the single warp.
inline std::vector<view_change> view_sweep() {
  std::vector<view_change> out;
  for (double degrees : {0.0, 10.0, 20.0, 30.0, 45.0})
    for (double scale : {1.0, 0.9, 0.75})
      if (degrees != 0.0 || scale != 1.0) out.push_back({degrees, scale});
  return out;
}

/// A copy of `im` under the view change `v` (bilinear, black outside; the default is the single
/// warp the night photos are matched under: 10 degrees, scale 0.9). `h` receives the homography
/// from `im` to the copy.
inline cv::Mat warped_copy(const cv::Mat& im, cv::Mat& h, view_change v = {}) {
  const cv::Mat r = cv::getRotationMatrix2D(
      cv::Point2f(static_cast<float>(im.cols) / 2, static_cast<float>(im.rows) / 2), v.degrees,
      v.scale);
  h = cv::Mat::eye(3, 3, CV_64F);
  r.copyTo(h.rowRange(0, 2));
  cv::Mat warped;
  cv::warpPerspective(im, warped, h, im.size());
  return warped;
}

/// Merges the ranking `r` into `into` (both best first; at equal ratios `into`'s matches stay
/// ahead). Pooling the rankings of several pairs puts one ratio threshold across all of them.
inline void pool_into(match_ranking& into, const match_ranking& r) {
  const auto middle = static_cast<std::ptrdiff_t>(into.by_ratio.size());
  into.by_ratio.insert(into.by_ratio.end(), r.by_ratio.begin(), r.by_ratio.end());
  std::inplace_merge(into.by_ratio.begin(), into.by_ratio.begin() + middle, into.by_ratio.end(),
                     [](const auto& x, const auto& y) { return x.first < y.first; });
  into.keypoints_first += r.keypoints_first;
  into.keypoints_second += r.keypoints_second;
}

/// Ranks the pair (a, b, h) with both extractors and pools the rankings into `into_without` and
/// `into_with`; the error of the first extraction that fails, if one does (nothing is pooled
/// then).
template <class Without, class With>
quadnav::status rank_and_pool(Without& without, With& with, const cv::Mat& a, const cv::Mat& b,
                              const cv::Mat& h, match_ranking& into_without,
                              match_ranking& into_with) {
  match_ranking rw, rq;
  QUADNAV_TRY(rank_matches(without, a, b, h, rw));
  QUADNAV_TRY(rank_matches(with, a, b, h, rq));
  pool_into(into_without, rw);
  pool_into(into_with, rq);
  return quadnav::status::success();
}

/// Two extractors' rankings of the same pairs, compared at both operating points: each one's
/// ratio-test matches, and each one's precision at the other's ratio-test recall (NaN: its
/// ranking never holds that many correct matches).
struct recall_comparison {
  match_count without, with;
  double with_at_without_recall = 0;
  double without_at_with_recall = 0;
};

inline recall_comparison compare_at_recall(const match_ranking& without, const match_ranking& with,
                                           float max_ratio = 0.8f) {
  recall_comparison c;
  c.without = at_ratio(without, max_ratio);
  c.with = at_ratio(with, max_ratio);
  c.with_at_without_recall = precision_at_correct(with, c.without.correct);
  c.without_at_with_recall = precision_at_correct(without, c.with.correct);
  return c;
}

}  // namespace quadnav_eval
