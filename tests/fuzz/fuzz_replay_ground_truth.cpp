// libFuzzer target: quadnav_cli::replay_input_detail::parse_gt_csv
// (examples/desktop/replay_input.hpp), the reader `quadnav replay` uses for an EuRoC folder's
// mocap0 / vicon0 / leica0 / state_groundtruth_estimate0 data.csv (4, 8 or 17 columns).
// Invariants: a ground truth read has finite poses with unit quaternions in strictly increasing
// time; a failure names the file and a line of the input (or says the file has no rows).
#include <cmath>
#include <string>

#include "fuzz_common.hpp"
#include "replay_input.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const std::string name = "data.csv";
  const std::string_view text = quadnav_fuzz::as_text(data, size);
  quadnav_cli::ground_truth gt;
  std::string err;
  if (quadnav_cli::replay_input_detail::parse_gt_csv(text, name, gt, err)) {
    const auto& poses = gt.traj.poses;
    QUADNAV_FUZZ_CHECK(!poses.empty() && poses.size() <= quadnav_fuzz::count_lines(text));
    for (std::size_t i = 0; i < poses.size(); ++i) {
      QUADNAV_FUZZ_CHECK(std::isfinite(poses[i].t) && poses[i].p.allFinite());
      QUADNAV_FUZZ_CHECK(poses[i].q.coeffs().allFinite() &&
                         std::abs(poses[i].q.norm() - 1.0) < 1e-9);
      if (i > 0) QUADNAV_FUZZ_CHECK(poses[i].t > poses[i - 1].t);
    }
  } else {
    QUADNAV_FUZZ_CHECK(
        quadnav_fuzz::names_line(err.c_str(), name, quadnav_fuzz::count_lines(text)) ||
        quadnav_fuzz::names_file(err.c_str(), name));
  }
  return 0;
}
