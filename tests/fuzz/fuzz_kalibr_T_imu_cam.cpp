// libFuzzer target: fusion::parse_kalibr_T_imu_cam (fusion/calibration.hpp), the reader of a
// camera's T_imu_cam in a Kalibr camchain-imucam.yaml. Invariants: the transform read has a
// unit quaternion and a finite translation; a failure is a parse_error with a message.
#include <cmath>

#include "fuzz_common.hpp"
#include "quadnav/fusion/calibration.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace quadnav;
  const std::string_view text = quadnav_fuzz::as_text(data, size);
  for (const char* cam : {"cam0", "cam1"}) {
    const auto t = fusion::parse_kalibr_T_imu_cam(text, cam);
    if (t.has_value()) {
      QUADNAV_FUZZ_CHECK(t->q.coeffs().allFinite() && std::abs(t->q.norm() - 1.0) < 1e-9);
      QUADNAV_FUZZ_CHECK(t->p.allFinite());
    } else {
      QUADNAV_FUZZ_CHECK(t.error().code() == errc::parse_error && t.error().message()[0] != '\0');
    }
  }
  return 0;
}
