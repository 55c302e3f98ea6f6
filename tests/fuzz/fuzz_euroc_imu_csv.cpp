// libFuzzer target: imu::parse_euroc_imu_csv (imu/euroc_reader.hpp), the reader of EuRoC/ASL
// imu0/data.csv files. Invariants: accepted samples are finite with strictly increasing
// non-negative ns timestamps; every issue names a line of the input, in increasing order, with
// a reason; a failure is empty_input with `out` untouched.
#include <cmath>
#include <vector>

#include "fuzz_common.hpp"
#include "quadnav/imu/euroc_reader.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace quadnav;
  const std::string_view text = quadnav_fuzz::as_text(data, size);
  const std::size_t lines = quadnav_fuzz::count_lines(text);
  std::vector<imu::imu_sample<double>> out(1);
  out[0].t_ns = -7;  // a sample already there: kept, and never compared with the new ones
  std::vector<imu::csv_issue> issues;
  const status s = imu::parse_euroc_imu_csv(text, out, &issues);
  QUADNAV_FUZZ_CHECK(out.size() >= 1 && out[0].t_ns == -7);
  if (s.ok()) {
    QUADNAV_FUZZ_CHECK(out.size() >= 2);
    for (std::size_t i = 1; i < out.size(); ++i) {
      QUADNAV_FUZZ_CHECK(out[i].t_ns >= 0);
      QUADNAV_FUZZ_CHECK(out[i].gyro.allFinite() && out[i].accel.allFinite());
      if (i > 1) QUADNAV_FUZZ_CHECK(out[i].t_ns > out[i - 1].t_ns);
    }
  } else {
    QUADNAV_FUZZ_CHECK(s.code() == errc::empty_input);
    QUADNAV_FUZZ_CHECK(s.message() != nullptr && s.message()[0] != '\0');
    QUADNAV_FUZZ_CHECK(out.size() == 1);
  }
  const std::size_t accepted = out.size() - 1;
  QUADNAV_FUZZ_CHECK(accepted + issues.size() <= lines);
  for (std::size_t i = 0; i < issues.size(); ++i) {
    QUADNAV_FUZZ_CHECK(issues[i].line >= 1 && issues[i].line <= lines);
    QUADNAV_FUZZ_CHECK(i == 0 || issues[i].line > issues[i - 1].line);
    QUADNAV_FUZZ_CHECK(issues[i].reason != nullptr && issues[i].reason[0] != '\0');
  }
  return 0;
}
