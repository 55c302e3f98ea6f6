// libFuzzer target: imu::parse_kalibr_imu_yaml (imu/imu_model.hpp), the reader of the noise
// densities of a Kalibr imu.yaml. Invariants: the four densities read are finite and positive;
// a failure is a parse_error with a message.
#include <cmath>

#include "fuzz_common.hpp"
#include "quadnav/imu/imu_model.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace quadnav;
  const auto d = imu::parse_kalibr_imu_yaml(quadnav_fuzz::as_text(data, size));
  if (d.has_value()) {
    for (double v :
         {d->accel_noise_density, d->accel_random_walk, d->gyro_noise_density, d->gyro_random_walk})
      QUADNAV_FUZZ_CHECK(std::isfinite(v) && v > 0.0);
  } else {
    QUADNAV_FUZZ_CHECK(d.error().code() == errc::parse_error && d.error().message()[0] != '\0');
  }
  return 0;
}
