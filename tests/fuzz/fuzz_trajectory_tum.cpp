// libFuzzer target: metrics::parse_tum, the reader of TUM (t tx ty tz qx qy qz qw; also rpg_trajectory_evaluation's stamped_*.txt).
// The invariants are those of fuzz_trajectory_common.hpp.
#include "fuzz_trajectory_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  quadnav_fuzz::check_trajectory(quadnav_fuzz::as_text(data, size),
                                 quadnav::metrics::trajectory_format::tum);
  return 0;
}
