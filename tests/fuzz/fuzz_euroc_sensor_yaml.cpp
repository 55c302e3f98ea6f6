// libFuzzer target: camera::parse_euroc_sensor_yaml and camera::parse_sensor_T_BS
// (camera/calibration.hpp), the readers of EuRoC sensor.yaml files. Invariants: a calibration
// read has a valid model, a resolution in [2, 32767], a rigid finite T_BS and a positive rate;
// a failure says why in a diagnostic naming the file and a line of the input.
#include "fuzz_calibration_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace quadnav;
  static const std::string name = "sensor.yaml";
  const std::string_view text = quadnav_fuzz::as_text(data, size);
  const std::size_t lines = quadnav_fuzz::yaml_lines(text);
  std::string diag;
  const auto cam = camera::parse_euroc_sensor_yaml(text, name, &diag);
  if (cam.has_value()) {
    quadnav_fuzz::check_camera(*cam);
  } else {
    quadnav_fuzz::check_failure(cam.error(), diag, name, lines);
  }
  diag.clear();
  const auto T = camera::parse_sensor_T_BS(text, name, &diag);
  if (T.has_value()) {
    QUADNAV_FUZZ_CHECK(quadnav_fuzz::is_rigid(*T));
    if (cam.has_value()) QUADNAV_FUZZ_CHECK(T->isApprox(cam->body_T_cam));
  } else {
    quadnav_fuzz::check_failure(T.error(), diag, name, lines);
    QUADNAV_FUZZ_CHECK(!cam.has_value());  // a camera read implies its T_BS read
  }
  return 0;
}
