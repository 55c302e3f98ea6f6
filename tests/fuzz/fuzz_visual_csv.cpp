// libFuzzer target: sim::parse_visual_csv (sim/patrol_io.hpp), the reader of the visual_poses.csv
// files `quadnav simulate` writes. Invariants: every measurement read has finite times, a finite
// position and a unit quaternion; a failure names the file and a line of the input.
#include <cmath>
#include <cstring>

#include "fuzz_common.hpp"
#include "quadnav/sim/patrol_io.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace quadnav;
  static const std::string name = "visual_poses.csv";
  const std::string_view text = quadnav_fuzz::as_text(data, size);
  metrics::error_text err;
  const auto r = sim::parse_visual_csv(text, name, &err);
  if (r.has_value()) {
    QUADNAV_FUZZ_CHECK(r->size() <= quadnav_fuzz::count_lines(text));
    for (const sim::visual_pose_measurement& m : *r) {
      QUADNAV_FUZZ_CHECK(std::isfinite(m.t_meas) && std::isfinite(m.t_arrival));
      QUADNAV_FUZZ_CHECK(m.p.allFinite() && std::abs(m.q.norm() - 1.0) < 1e-9);
    }
  } else {
    QUADNAV_FUZZ_CHECK(std::strcmp(r.error().message(), err.c_str()) == 0);
    QUADNAV_FUZZ_CHECK(
        quadnav_fuzz::names_line(err.c_str(), name, quadnav_fuzz::count_lines(text)));
  }
  return 0;
}
