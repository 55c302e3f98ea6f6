// libFuzzer target: metrics::parse_euroc_csv, the reader of EuRoC/ASL ground-truth csv (8 or 17 columns).
// The invariants are those of fuzz_trajectory_common.hpp.
#include "fuzz_trajectory_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  quadnav_fuzz::check_trajectory(quadnav_fuzz::as_text(data, size),
                                 quadnav::metrics::trajectory_format::euroc);
  return 0;
}
