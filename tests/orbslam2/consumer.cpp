// An ORB-SLAM2-shaped consumer of the drop-in, built with ORB-SLAM2's compiler flags
// (tests/CMakeLists.txt): a stereo Frame that holds pointers to the left and right extractors as
// ORB-SLAM2's Frame does, extracts both images on two std::threads through operator(), reads the
// scale tables, and refines stereo matches on `mvImagePyramid[octave].rowRange(...).colRange(...)`
// windows with a sum of absolute differences, the way ORB-SLAM2's ComputeStereoMatches reads
// the pyramid. Exits 0 when every check holds, 1 otherwise (printing what failed).
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <string>
#include <thread>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "ORBextractor.h"

namespace ORB_SLAM2 {

int DescriptorDistance(const cv::Mat& a, const cv::Mat& b) {
  int dist = 0;
  for (int i = 0; i < 32; ++i)
    dist += __builtin_popcount(
        static_cast<unsigned>(a.at<std::uint8_t>(0, i) ^ b.at<std::uint8_t>(0, i)));
  return dist;
}

class Frame {
 public:
  Frame(const cv::Mat& imLeft, const cv::Mat& imRight, ORBextractor* extractorLeft,
        ORBextractor* extractorRight)
      : mpORBextractorLeft(extractorLeft), mpORBextractorRight(extractorRight) {
    mnScaleLevels = mpORBextractorLeft->GetLevels();
    mfScaleFactor = mpORBextractorLeft->GetScaleFactor();
    mvScaleFactors = mpORBextractorLeft->GetScaleFactors();
    mvInvScaleFactors = mpORBextractorLeft->GetInverseScaleFactors();
    mvLevelSigma2 = mpORBextractorLeft->GetScaleSigmaSquares();
    mvInvLevelSigma2 = mpORBextractorLeft->GetInverseScaleSigmaSquares();

    std::thread threadLeft(&Frame::ExtractORB, this, 0, imLeft);
    std::thread threadRight(&Frame::ExtractORB, this, 1, imRight);
    threadLeft.join();
    threadRight.join();
    N = static_cast<int>(mvKeys.size());
    ComputeStereoMatches();
  }

  void ExtractORB(int flag, const cv::Mat& im) {
    if (flag == 0)
      (*mpORBextractorLeft)(im, cv::Mat(), mvKeys, mDescriptors);
    else
      (*mpORBextractorRight)(im, cv::Mat(), mvKeysRight, mDescriptorsRight);
  }

  // Descriptor matching within a row band and the level above or below, then an SAD search of
  // +-5 px over 11x11 windows of the pyramid level. The shipped EuRoC pair is not rectified (rows
  // differ by about 12 px), so the band is wider than ORB-SLAM2's 2 scale px and the right
  // window sits on the right keypoint's row.
  void ComputeStereoMatches() {
    mvuRight.assign(static_cast<std::size_t>(N), -1.0f);
    const int thOrbDist = 50;
    const int w = 5, L = 5;
    for (int iL = 0; iL < N; ++iL) {
      const cv::KeyPoint& kpL = mvKeys[static_cast<std::size_t>(iL)];
      const int levelL = kpL.octave;
      const float band = 20.0f * mvScaleFactors[static_cast<std::size_t>(levelL)];
      int bestDist = 256;
      std::size_t bestIdxR = 0;
      for (std::size_t iR = 0; iR < mvKeysRight.size(); ++iR) {
        const cv::KeyPoint& kpR = mvKeysRight[iR];
        if (kpR.octave < levelL - 1 || kpR.octave > levelL + 1) continue;
        if (std::fabs(kpR.pt.y - kpL.pt.y) > band) continue;
        if (kpR.pt.x > kpL.pt.x + 4.0f || kpR.pt.x < kpL.pt.x - 120.0f) continue;
        const int dist =
            DescriptorDistance(mDescriptors.row(iL), mDescriptorsRight.row(static_cast<int>(iR)));
        if (dist < bestDist) {
          bestDist = dist;
          bestIdxR = iR;
        }
      }
      if (bestDist >= thOrbDist) continue;
      const cv::KeyPoint& kpR = mvKeysRight[bestIdxR];
      const float scaleFactor = mvInvScaleFactors[static_cast<std::size_t>(levelL)];
      const int uL = static_cast<int>(std::round(kpL.pt.x * scaleFactor));
      const int vL = static_cast<int>(std::round(kpL.pt.y * scaleFactor));
      const int uR0 = static_cast<int>(std::round(kpR.pt.x * scaleFactor));
      const int vR = static_cast<int>(std::round(kpR.pt.y * scaleFactor));
      const cv::Mat& left = mpORBextractorLeft->mvImagePyramid[static_cast<std::size_t>(levelL)];
      const cv::Mat& right = mpORBextractorRight->mvImagePyramid[static_cast<std::size_t>(levelL)];
      if (vL - w < 0 || vL + w + 1 > left.rows || uL - w < 0 || uL + w + 1 > left.cols) continue;
      if (vR - w < 0 || vR + w + 1 > right.rows || uR0 - L - w < 0 || uR0 + L + w + 1 > right.cols)
        continue;
      cv::Mat IL = left.rowRange(vL - w, vL + w + 1).colRange(uL - w, uL + w + 1);
      IL.convertTo(IL, CV_32F);
      IL = IL - IL.at<float>(w, w) * cv::Mat::ones(IL.rows, IL.cols, CV_32F);
      float bestSAD = 1e30f;
      int bestInc = 0;
      for (int inc = -L; inc <= L; ++inc) {
        cv::Mat IR = right.rowRange(vR - w, vR + w + 1).colRange(uR0 + inc - w, uR0 + inc + w + 1);
        IR.convertTo(IR, CV_32F);
        IR = IR - IR.at<float>(w, w) * cv::Mat::ones(IR.rows, IR.cols, CV_32F);
        const float dist = static_cast<float>(cv::norm(IL, IR, cv::NORM_L1));
        if (dist < bestSAD) {
          bestSAD = dist;
          bestInc = inc;
        }
      }
      if (bestInc == -L || bestInc == L) continue;  // no minimum inside the search
      mvuRight[static_cast<std::size_t>(iL)] =
          static_cast<float>(uR0 + bestInc) * mvScaleFactors[static_cast<std::size_t>(levelL)];
      ++mnMatches;
    }
  }

  ORBextractor* mpORBextractorLeft;
  ORBextractor* mpORBextractorRight;
  int N = 0;
  std::vector<cv::KeyPoint> mvKeys, mvKeysRight;
  cv::Mat mDescriptors, mDescriptorsRight;
  std::vector<float> mvuRight;
  int mnMatches = 0;
  int mnScaleLevels = 0;
  float mfScaleFactor = 0.0f;
  std::vector<float> mvScaleFactors, mvInvScaleFactors, mvLevelSigma2, mvInvLevelSigma2;
};

}  // namespace ORB_SLAM2

namespace {

int failures = 0;

void check(bool ok, const char* what) {
  if (!ok) {
    std::printf("FAILED: %s\n", what);
    ++failures;
  }
}

cv::Mat load(const char* cam, const char* name) {
  return cv::imread(
      std::string(QUADNAV_TEST_DATA_DIR) + "/euroc/V1_01_easy_mini/mav0/" + cam + "/data/" + name,
      cv::IMREAD_GRAYSCALE);
}

}  // namespace

int main() {
  using ORB_SLAM2::ORBextractor;
  // As ORB-SLAM2's Tracking builds them from the EuRoC settings file.
  ORBextractor* left = new ORBextractor(1000, 1.2f, 8, 20, 7);
  ORBextractor* right = new ORBextractor(1000, 1.2f, 8, 20, 7);
  const char* names[] = {"1403715274312143104.png", "1403715274362142976.png"};
  for (const char* name : names) {
    const cv::Mat imLeft = load("cam0", name), imRight = load("cam1", name);
    if (imLeft.empty() || imRight.empty()) {
      std::printf("FAILED: the shipped EuRoC pair %s is missing\n", name);
      return 1;
    }
    ORB_SLAM2::Frame frame(imLeft, imRight, left, right);
    check(left->last_status().ok() && right->last_status().ok(), "both extractions succeed");
    check(frame.mnScaleLevels == 8 && frame.mvScaleFactors.size() == 8, "8 scale levels");
    check(frame.N >= 900 && frame.mvKeysRight.size() >= 900, "about 1000 keypoints per image");
    check(frame.mDescriptors.rows == frame.N && frame.mDescriptors.cols == 32 &&
              frame.mDescriptors.type() == CV_8U,
          "one 32-byte descriptor row per left keypoint");
    check(frame.mDescriptorsRight.rows == static_cast<int>(frame.mvKeysRight.size()),
          "one descriptor row per right keypoint");
    int whole = 0;
    for (const cv::KeyPoint& k : frame.mvKeys)
      whole += k.size == std::floor(k.size) && k.size >= 31.0f;
    check(whole == frame.N, "keypoint sizes are ORB-SLAM's whole numbers");
    check(left->mvImagePyramid.size() == 8 && left->mvImagePyramid[0].size() == imLeft.size(),
          "the left pyramid starts at the frame's size");
    check(frame.mnMatches > 100, "more than 100 stereo matches refined on the pyramid");
    std::printf("%s: %d left / %zu right keypoints, %d stereo matches\n", name, frame.N,
                frame.mvKeysRight.size(), frame.mnMatches);
  }
  delete left;
  delete right;
  return failures == 0 ? 0 : 1;
}
