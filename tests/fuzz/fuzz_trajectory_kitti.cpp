// libFuzzer target: metrics::parse_kitti, the reader of KITTI poses (3x4 [R|t] a line).
// The invariants are those of fuzz_trajectory_common.hpp.
#include "fuzz_trajectory_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  quadnav_fuzz::check_trajectory(quadnav_fuzz::as_text(data, size),
                                 quadnav::metrics::trajectory_format::kitti);
  return 0;
}
