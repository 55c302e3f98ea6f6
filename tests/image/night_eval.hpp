// Night-frame quality evaluation of the enhancement policies with OpenCV ORB (1000 features).
//
// Used by tests/image/test_night_quality.cpp (asserting the quality thresholds) and by the
// `quadnav night` command (examples/desktop/cmd_night.cpp), which prints the tables recorded in
// bench/RESULTS.md. Not part of the library: it needs OpenCV imgcodecs/imgproc.
//
// Measures:
// - darkened real frames (night sensor model): ORB keypoint count vs the clean frame, and the
//   share of keypoints within 3 px of a clean-frame keypoint (structure, not noise);
// - the darkened graf1 -> graf3 pair: share of cross-checked Hamming matches that agree with the
//   ground-truth homography H1to3p within 3 px, vs the clean pair;
// - real night photos (LOL): keypoint count, and the share within 3 px of the keypoints of a
//   reference made by heavy denoising (Gaussian, sigma 2) plus histogram equalisation.
#pragma once

#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "quadnav/image/agc.hpp"
#include "quadnav/image/opencv.hpp"
#include "quadnav/image/sensor_model.hpp"

namespace quadnav_eval {

/// One policy under evaluation: a label and a function enhancing `in` into a new Mat.
struct policy_spec {
  std::string label;
  std::function<cv::Mat(const cv::Mat&)> run;
};

template <class Policy>
policy_spec make_policy(const std::string& label, Policy policy) {
  return {label, [policy](const cv::Mat& in) mutable {
            cv::Mat out(in.size(), CV_8UC1);
            if (!policy.apply(quadnav::view_of(in), quadnav::view_of(out)).ok()) out = in.clone();
            return out;
          }};
}

/// The policies compared side by side: none, truncated AGC at several tau (and both alphas),
/// AGCWD, IAGCWD. The first truncated entry labelled "truncated (default)" uses the defaults.
inline std::vector<policy_spec> policies_side_by_side() {
  namespace qi = quadnav::image;
  std::vector<policy_spec> p;
  p.push_back(make_policy("none", qi::no_enhancement{}));
  p.push_back(make_policy("truncated (default)", qi::truncated_agc{}));
  for (double alpha : {0.5, 0.75, 1.0}) {
    for (double tau : {0.0, 0.05, 0.1, 0.15, 0.2, 0.3, 0.5}) {
      qi::truncated_agc_params tp;
      tp.tau = tau;
      tp.alpha_low = tp.alpha_high = alpha;
      char buf[64];
      std::snprintf(buf, sizeof(buf), "truncated tau=%.2f alpha=%.2f", tau, alpha);
      p.push_back(make_policy(buf, qi::truncated_agc(tp)));
    }
  }
  p.push_back(make_policy("agcwd", qi::agcwd{}));
  p.push_back(make_policy("iagcwd", qi::iagcwd{}));
  return p;
}

inline std::vector<cv::KeyPoint> orb_keypoints(const cv::Mat& g) {
  static cv::Ptr<cv::ORB> orb = cv::ORB::create(1000);
  std::vector<cv::KeyPoint> kp;
  orb->detect(g, kp);
  return kp;
}

/// Share of `kp` lying within `radius` px of some keypoint of `ref` (0 when kp is empty).
inline double share_near(const std::vector<cv::KeyPoint>& kp, const std::vector<cv::KeyPoint>& ref,
                         double radius = 3.0) {
  if (kp.empty()) return 0.0;
  const double r2 = radius * radius;
  int near = 0;
  for (const auto& k : kp) {
    for (const auto& q : ref) {
      const double dx = static_cast<double>(k.pt.x - q.pt.x),
                   dy = static_cast<double>(k.pt.y - q.pt.y);
      if (dx * dx + dy * dy <= r2) {
        ++near;
        break;
      }
    }
  }
  return static_cast<double>(near) / static_cast<double>(kp.size());
}

/// Night frame of `clean` at `exposure` with `seed`.
inline cv::Mat darken(const cv::Mat& clean, double exposure, std::uint32_t seed) {
  quadnav::image::night_sensor_params sp;
  sp.exposure = exposure;
  sp.seed = seed;
  quadnav::image::night_sensor sensor(sp);
  cv::Mat out(clean.size(), CV_8UC1);
  if (!sensor.render(quadnav::view_of(clean), quadnav::view_of(out)).ok()) out = clean.clone();
  return out;
}

/// Result of one policy on one night frame.
struct policy_result {
  int keypoints = 0;
  double count_ratio = 0.0;  ///< keypoints / clean keypoints
  double share_near = 0.0;   ///< share within 3 px of a clean keypoint
};

struct frame_result {
  std::string name;
  double exposure = 0.0;
  double night_mean = 0.0;
  int clean_keypoints = 0;
  std::vector<policy_result> per_policy;  ///< same order as the policies
  /// A hard frame: ORB on the unenhanced night frame finds < 10 % of the clean count.
  bool hard() const { return !per_policy.empty() && per_policy[0].count_ratio < 0.10; }
};

/// Evaluates every policy on the night version of `clean`.
inline frame_result evaluate_frame(const std::string& name, const cv::Mat& clean, double exposure,
                                   std::uint32_t seed, std::vector<policy_spec>& policies) {
  frame_result fr;
  fr.name = name;
  fr.exposure = exposure;
  const auto kc = orb_keypoints(clean);
  fr.clean_keypoints = static_cast<int>(kc.size());
  const cv::Mat night = darken(clean, exposure, seed);
  fr.night_mean = cv::mean(night)[0];
  for (auto& p : policies) {
    const cv::Mat e = p.run(night);
    const auto k = orb_keypoints(e);
    policy_result r;
    r.keypoints = static_cast<int>(k.size());
    r.count_ratio =
        kc.empty() ? 0.0 : static_cast<double>(k.size()) / static_cast<double>(kc.size());
    r.share_near = share_near(k, kc);
    fr.per_policy.push_back(r);
  }
  return fr;
}

/// Share of correct graf1 -> graf3 matches (cross-checked Hamming, homography error < 3 px).
inline double correct_match_share(const cv::Mat& a, const cv::Mat& b, const cv::Mat& h,
                                  int* n_matches = nullptr) {
  static cv::Ptr<cv::ORB> orb = cv::ORB::create(1000);
  std::vector<cv::KeyPoint> ka, kb;
  cv::Mat da, db;
  orb->detectAndCompute(a, cv::noArray(), ka, da);
  orb->detectAndCompute(b, cv::noArray(), kb, db);
  if (da.empty() || db.empty()) {
    if (n_matches) *n_matches = 0;
    return 0.0;
  }
  cv::BFMatcher matcher(cv::NORM_HAMMING, true);
  std::vector<cv::DMatch> m;
  matcher.match(da, db, m);
  int correct = 0;
  for (const auto& d : m) {
    const cv::Point2f p = ka[static_cast<std::size_t>(d.queryIdx)].pt;
    const cv::Point2f q = kb[static_cast<std::size_t>(d.trainIdx)].pt;
    const double x = static_cast<double>(p.x), y = static_cast<double>(p.y);
    const double w = h.at<double>(2, 0) * x + h.at<double>(2, 1) * y + h.at<double>(2, 2);
    const double u = (h.at<double>(0, 0) * x + h.at<double>(0, 1) * y + h.at<double>(0, 2)) / w;
    const double v = (h.at<double>(1, 0) * x + h.at<double>(1, 1) * y + h.at<double>(1, 2)) / w;
    const double du = u - static_cast<double>(q.x), dv = v - static_cast<double>(q.y);
    if (du * du + dv * dv < 9.0) ++correct;
  }
  if (n_matches) *n_matches = static_cast<int>(m.size());
  return m.empty() ? 0.0 : static_cast<double>(correct) / static_cast<double>(m.size());
}

/// The graf pair at one exposure: per policy, the mean share of correct matches over `seeds`.
struct pair_result {
  double exposure = 0.0;
  double clean_share = 0.0;
  std::vector<double> share;  ///< per policy
  std::vector<int> matches;   ///< per policy (first seed)
};

inline pair_result evaluate_pair(const cv::Mat& g1, const cv::Mat& g3, const cv::Mat& h,
                                 double exposure, std::vector<policy_spec>& policies, int seeds = 3,
                                 std::uint32_t seed0 = 1) {
  pair_result pr;
  pr.exposure = exposure;
  pr.clean_share = correct_match_share(g1, g3, h);
  pr.share.assign(policies.size(), 0.0);
  pr.matches.assign(policies.size(), 0);
  for (int s = 0; s < seeds; ++s) {
    const cv::Mat n1 = darken(g1, exposure, seed0 + static_cast<std::uint32_t>(100 + 2 * s));
    const cv::Mat n3 = darken(g3, exposure, seed0 + static_cast<std::uint32_t>(101 + 2 * s));
    for (std::size_t i = 0; i < policies.size(); ++i) {
      int nm = 0;
      pr.share[i] += correct_match_share(policies[i].run(n1), policies[i].run(n3), h, &nm) / seeds;
      if (s == 0) pr.matches[i] = nm;
    }
  }
  return pr;
}

/// A real night photo: per policy, the keypoint count and the share within 3 px of the
/// keypoints of the structure reference (Gaussian sigma 2, then histogram equalisation).
struct real_result {
  std::string name;
  double mean = 0.0;
  int reference_keypoints = 0;
  std::vector<policy_result> per_policy;  ///< count_ratio relative to the reference count
};

inline real_result evaluate_real(const std::string& name, const cv::Mat& night,
                                 std::vector<policy_spec>& policies) {
  real_result rr;
  rr.name = name;
  rr.mean = cv::mean(night)[0];
  cv::Mat blurred, ref;
  cv::GaussianBlur(night, blurred, cv::Size(0, 0), 2.0);
  cv::equalizeHist(blurred, ref);
  const auto kr = orb_keypoints(ref);
  rr.reference_keypoints = static_cast<int>(kr.size());
  for (auto& p : policies) {
    const auto k = orb_keypoints(p.run(night));
    policy_result r;
    r.keypoints = static_cast<int>(k.size());
    r.count_ratio =
        kr.empty() ? 0.0 : static_cast<double>(k.size()) / static_cast<double>(kr.size());
    r.share_near = share_near(k, kr);
    rr.per_policy.push_back(r);
  }
  return rr;
}

/// Frames darkened by the sensor model: opencv-doc images and the shipped EuRoC frames.
struct named_image {
  std::string name;
  cv::Mat gray;
};

inline std::vector<named_image> load_clean_frames(const std::string& opencv_doc_dir,
                                                  const std::string& test_data_dir) {
  std::vector<named_image> out;
  for (const char* f : {"graf1.png", "graf3.png", "box.png", "box_in_scene.png", "aloeL.jpg",
                        "left01.jpg", "home.jpg", "building.jpg", "fruits.jpg", "leuvenA.jpg",
                        "rubberwhale1.png", "basketball1.png"}) {
    cv::Mat m = cv::imread(opencv_doc_dir + "/" + f, cv::IMREAD_GRAYSCALE);
    if (!m.empty()) out.push_back({f, m});
  }
  const char* euroc[] = {"1403715274312143104.png", "1403715274512143104.png",
                         "1403715274712143104.png", "1403715274912143104.png",
                         "1403715275212143104.png"};
  for (const char* f : euroc) {
    cv::Mat m = cv::imread(test_data_dir + "/euroc/V1_01_easy_mini/mav0/cam0/data/" + f,
                           cv::IMREAD_GRAYSCALE);
    if (!m.empty()) out.push_back({std::string("euroc/") + f, m});
  }
  return out;
}

/// LUT error of the row-subsampled histogram against the full one, for the default policy:
/// the largest difference over the levels present in the frame and the mean absolute
/// difference per pixel (gray levels).
struct subsample_error {
  int max_level_diff = 0;
  double mean_pixel_diff = 0.0;
};
inline subsample_error lut_error_of_subsampling(const cv::Mat& night, int row_step) {
  namespace qi = quadnav::image;
  cv::Mat out(night.size(), CV_8UC1);
  qi::truncated_agc full;
  qi::truncated_agc_params p;
  p.row_step = row_step;
  qi::truncated_agc sub(p);
  subsample_error e;
  if (!full.apply(quadnav::view_of(night), quadnav::view_of(out)).ok() ||
      !sub.apply(quadnav::view_of(night), quadnav::view_of(out)).ok())
    return e;
  const auto& h = full.histogram();
  double sum = 0.0;
  for (int a = 0; a < 256; ++a) {
    if (h.bins[a] == 0) continue;
    const int d = std::abs(int{full.lut().v[a]} - int{sub.lut().v[a]});
    e.max_level_diff = std::max(e.max_level_diff, d);
    sum += static_cast<double>(d) * h.bins[a];
  }
  e.mean_pixel_diff = h.count ? sum / h.count : 0.0;
  return e;
}

inline double median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

/// Summary per policy over the hard frames (< 10 % of the clean count before enhancement).
struct policy_summary {
  std::string label;
  int hard_frames = 0;
  int hard_frames_count_ok = 0;  ///< hard frames where count >= 80 % of clean
  double min_count_ratio = 0.0;
  double median_count_ratio = 0.0;
  double median_share_near = 0.0;
  /// min of share / clean share (graf pair) over the exposures where some policy reaches 0.9x
  double min_pair_vs_clean = 0.0;
  double mean_pair_vs_clean = 0.0;  ///< mean over all exposures

  /// The smallest margin over the three quality thresholds (negative: one is missed).
  double margin() const {
    return std::min({min_count_ratio - 0.8, median_share_near - 0.70, min_pair_vs_clean - 0.9});
  }
};

inline std::vector<policy_summary> summarise(const std::vector<policy_spec>& policies,
                                             const std::vector<frame_result>& frames,
                                             const std::vector<pair_result>& pairs) {
  std::vector<policy_summary> out;
  for (std::size_t i = 0; i < policies.size(); ++i) {
    policy_summary s;
    s.label = policies[i].label;
    std::vector<double> ratios, shares;
    for (const auto& f : frames) {
      if (!f.hard()) continue;
      ++s.hard_frames;
      ratios.push_back(f.per_policy[i].count_ratio);
      shares.push_back(f.per_policy[i].share_near);
      if (f.per_policy[i].count_ratio >= 0.8) ++s.hard_frames_count_ok;
    }
    s.min_count_ratio = ratios.empty() ? 0.0 : *std::min_element(ratios.begin(), ratios.end());
    s.median_count_ratio = median(ratios);
    s.median_share_near = median(shares);
    double mn = 1e9, sum = 0.0;
    for (const auto& p : pairs) {
      const double r = p.clean_share > 0.0 ? p.share[i] / p.clean_share : 0.0;
      sum += r;
      // Exposures where no policy reaches 0.9x the clean pair do not decide the ranking.
      double best = 0.0;
      for (double v : p.share) best = std::max(best, p.clean_share > 0.0 ? v / p.clean_share : 0.0);
      if (best >= 0.9) mn = std::min(mn, r);
    }
    s.min_pair_vs_clean = mn > 1e8 ? 0.0 : mn;
    s.mean_pair_vs_clean = pairs.empty() ? 0.0 : sum / static_cast<double>(pairs.size());
    out.push_back(s);
  }
  return out;
}

}  // namespace quadnav_eval
