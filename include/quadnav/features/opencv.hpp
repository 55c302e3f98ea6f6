/// @file
/// OpenCV adapters: `std::vector<cv::KeyPoint>` + `cv::Mat` descriptors around the embedded
/// extractor, and an ORB-SLAM2/3-shaped drop-in `ORBextractor`.
///
/// These allocate (OpenCV containers); the embedded API in orb.hpp does not.
#pragma once

#include <cstdint>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>

#include "quadnav/features/orb.hpp"

namespace quadnav::features {

/// An OpenCV keypoint with ORB-SLAM's fields (pt in level-0 pixels, octave, size, angle,
/// response).
inline cv::KeyPoint to_cv(const orb_keypoint& k) {
  return cv::KeyPoint(k.x, k.y, k.size, k.angle, k.response, k.octave);
}

/// Extracts from a CV_8UC1 `image` (mask: empty or CV_8UC1 of the same size) into OpenCV
/// containers. `descriptors` becomes n x 32 CV_8U.
template <class Extractor>
status extract_cv(Extractor& orb, const cv::Mat& image, const cv::Mat& mask,
                  std::vector<cv::KeyPoint>& keypoints, cv::Mat& descriptors,
                  std::vector<orb_keypoint>& kp_buf, std::vector<orb_descriptor>& desc_buf) {
  if (image.empty()) return status(errc::empty_input, "the image is empty");
  if (image.type() != CV_8UC1) return status(errc::unsupported_format, "the image must be CV_8UC1");
  if (!mask.empty() && mask.type() != CV_8UC1)
    return status(errc::unsupported_format, "the mask must be CV_8UC1");
  QUADNAV_TRY(Extractor::check_params(orb.params()));  // before sizing buffers from them
  const std::size_t cap = Extractor::max_keypoints_for(orb.params());
  if (kp_buf.size() < cap) kp_buf.resize(cap);
  if (desc_buf.size() < cap) desc_buf.resize(cap);
  const const_gray8_view v(image.data, image.cols, image.rows,
                           static_cast<std::ptrdiff_t>(image.step));
  const const_gray8_view m = mask.empty()
                                 ? const_gray8_view()
                                 : const_gray8_view(mask.data, mask.cols, mask.rows,
                                                    static_cast<std::ptrdiff_t>(mask.step));
  auto n = orb.extract(v, m, kp_buf, desc_buf);
  if (!n.has_value()) return n.error();
  keypoints.resize(*n);
  for (std::size_t i = 0; i < *n; ++i) keypoints[i] = to_cv(kp_buf[i]);
  descriptors.create(static_cast<int>(*n), 32, CV_8U);
  for (std::size_t i = 0; i < *n; ++i)
    std::memcpy(descriptors.ptr<std::uint8_t>(static_cast<int>(i)), desc_buf[i].bytes, 32);
  return status::success();
}

/// The keypoint spread of the ORB-SLAM drop-in (`ORBextractor`'s last constructor argument).
enum class dropin_spread : std::uint8_t {
  /// ORB-SLAM2/3's rule (the default): the quadtree over each level's whole budget, one keypoint
  /// per node, after the per-cell FAST threshold fallback (`spread_by = quadtree, spread = 1,
  /// oversample = 1` in orb_params).
  orbslam,
  /// quadnav's default spread (`orb_params{}`: 0.4 of each level's budget placed by ANMS among the
  /// strongest two budgets, the rest by FAST score; docs/features.md compares the two).
  quadnav,
};

/// A drop-in for ORB-SLAM2's `ORB_SLAM2::ORBextractor` and ORB-SLAM3's `ORB_SLAM3::ORBextractor`:
/// the same constructor, accessors, `mvImagePyramid` and call operators (docs/features.md shows
/// the few lines to change in ORB-SLAM). By default it distributes keypoints by ORB-SLAM's rule
/// and reports `KeyPoint::size` as ORB-SLAM does (`int(31 * scale^octave)`, a whole number);
/// `dropin_spread::quadnav` selects quadnav's spread instead. On bad input the outputs are
/// cleared and `last_status()` says why (ORB-SLAM's own class asserts).
template <class Enhancement = image::no_enhancement>
class ORBextractor {  // NOLINT(readability-identifier-naming): ORB-SLAM's name
 public:
  /// ORB-SLAM's five arguments, plus the spread rule (ORB-SLAM's by default). Invalid values (say
  /// nlevels 0) leave the scale vectors and `mvImagePyramid` empty, and every call fails with
  /// invalid_argument (`last_status()`).
  ORBextractor(int nfeatures, float scaleFactor, int nlevels, int iniThFAST, int minThFAST,
               dropin_spread spread = dropin_spread::orbslam)
      : orb_(make_params(nfeatures, scaleFactor, nlevels, iniThFAST, minThFAST, spread)),
        spread_(spread) {
    if (!orb_extractor<Enhancement>::check_params(orb_.params()).ok()) nlevels = 0;
    float s = 1.0f;
    for (int l = 0; l < nlevels; ++l) {
      if (l > 0) s *= scaleFactor;
      mvScaleFactor.push_back(s);
      mvLevelSigma2.push_back(s * s);
    }
    for (int l = 0; l < nlevels; ++l) {
      mvInvScaleFactor.push_back(1.0f / mvScaleFactor[static_cast<std::size_t>(l)]);
      mvInvLevelSigma2.push_back(1.0f / mvLevelSigma2[static_cast<std::size_t>(l)]);
    }
    mvImagePyramid.resize(static_cast<std::size_t>(nlevels));
  }

  /// ORB-SLAM2: keypoints in level-0 pixels, descriptors n x 32 CV_8U.
  void operator()(cv::InputArray image, cv::InputArray mask, std::vector<cv::KeyPoint>& keypoints,
                  cv::OutputArray descriptors) {
    cv::Mat d;
    status_ = extract_cv(orb_, image.getMat(), mask.getMat(), keypoints, d, kp_buf_, desc_buf_);
    if (!status_.ok()) {
      keypoints.clear();
      descriptors.release();
      clear_pyramid();
      return;
    }
    orbslam_sizes(keypoints);
    d.copyTo(descriptors);
    publish_pyramid();
  }

  /// ORB-SLAM3: keypoints whose x lies in [vLappingArea[0], vLappingArea[1]] go to the end (the
  /// stereo-fisheye overlap); returns the number of the others, which come first.
  int operator()(cv::InputArray image, cv::InputArray mask, std::vector<cv::KeyPoint>& keypoints,
                 cv::OutputArray descriptors, std::vector<int>& vLappingArea) {
    std::vector<cv::KeyPoint> all;
    cv::Mat d;
    status_ = extract_cv(orb_, image.getMat(), mask.getMat(), all, d, kp_buf_, desc_buf_);
    if (!status_.ok() || vLappingArea.size() < 2) {
      if (status_.ok()) status_ = status(errc::invalid_argument, "vLappingArea needs two values");
      keypoints.clear();
      descriptors.release();
      clear_pyramid();
      return 0;
    }
    orbslam_sizes(all);
    const int n = static_cast<int>(all.size());
    keypoints.assign(all.size(), cv::KeyPoint());
    cv::Mat out(n, 32, CV_8U);
    int mono = 0, stereo = n - 1;
    for (int i = 0; i < n; ++i) {
      const float x = all[static_cast<std::size_t>(i)].pt.x;
      const bool lapping =
          x >= static_cast<float>(vLappingArea[0]) && x <= static_cast<float>(vLappingArea[1]);
      const int j = lapping ? stereo-- : mono++;
      keypoints[static_cast<std::size_t>(j)] = all[static_cast<std::size_t>(i)];
      d.row(i).copyTo(out.row(j));
    }
    out.copyTo(descriptors);
    publish_pyramid();
    return mono;
  }

  int inline GetLevels() const { return orb_.levels(); }
  float inline GetScaleFactor() const { return orb_.params().scale_factor; }
  std::vector<float> inline GetScaleFactors() const { return mvScaleFactor; }
  std::vector<float> inline GetInverseScaleFactors() const { return mvInvScaleFactor; }
  std::vector<float> inline GetScaleSigmaSquares() const { return mvLevelSigma2; }
  std::vector<float> inline GetInverseScaleSigmaSquares() const { return mvInvLevelSigma2; }

  /// The pyramid of the last frame (headers on the extractor's buffers, valid until the next
  /// call; empty headers after a failed call), as ORB-SLAM's stereo matcher reads it.
  std::vector<cv::Mat> mvImagePyramid;

  status last_status() const noexcept { return status_; }
  /// The spread rule chosen at construction.
  dropin_spread spread() const noexcept { return spread_; }
  orb_extractor<Enhancement>& extractor() noexcept { return orb_; }

 protected:
  std::vector<float> mvScaleFactor, mvInvScaleFactor, mvLevelSigma2, mvInvLevelSigma2;

 private:
  static orb_params make_params(int n, float s, int l, int ini, int min, dropin_spread spread) {
    orb_params p;
    if (spread == dropin_spread::orbslam) {
      p.spread_by = spread_rule::quadtree;
      p.spread = 1.0f;
      p.oversample = 1.0f;
    }
    p.nfeatures = n;
    p.scale_factor = s;
    p.nlevels = l;
    p.ini_threshold = ini;
    p.min_threshold = min;
    return p;
  }
  // ORB-SLAM2/3 store PATCH_SIZE * mvScaleFactor[level] in an int before it becomes the
  // keypoint's size: 31, 37, 44, 53, 64, 77, 92, 111 for 8 levels of 1.2.
  void orbslam_sizes(std::vector<cv::KeyPoint>& kps) const {
    for (cv::KeyPoint& k : kps) {
      const int scaled = static_cast<int>(static_cast<float>(detail::orb_patch) *
                                          mvScaleFactor[static_cast<std::size_t>(k.octave)]);
      k.size = static_cast<float>(scaled);
    }
  }
  void clear_pyramid() {
    for (auto& m : mvImagePyramid) m = cv::Mat();
  }
  void publish_pyramid() {
    for (int l = 0; l < orb_.levels(); ++l) {
      const auto v = orb_.level(l);
      mvImagePyramid[static_cast<std::size_t>(l)] =
          cv::Mat(v.height(), v.width(), CV_8UC1, const_cast<std::uint8_t*>(v.data()),
                  static_cast<std::size_t>(v.stride()));
    }
  }

  orb_extractor<Enhancement> orb_;
  std::vector<orb_keypoint> kp_buf_;
  std::vector<orb_descriptor> desc_buf_;
  dropin_spread spread_;
  status status_{};
};

}  // namespace quadnav::features
