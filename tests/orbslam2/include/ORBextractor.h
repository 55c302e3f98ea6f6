// ORB-SLAM2's include/ORBextractor.h after the switch described in docs/features.md: the class
// body replaced by quadnav's drop-in.
#ifndef ORBEXTRACTOR_H
#define ORBEXTRACTOR_H

#include "quadnav/features/opencv.hpp"

namespace ORB_SLAM2 {
using ORBextractor = quadnav::features::ORBextractor<>;
}  // namespace ORB_SLAM2

#endif  // ORBEXTRACTOR_H
