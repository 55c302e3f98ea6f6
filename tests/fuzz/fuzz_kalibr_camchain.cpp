// libFuzzer target: camera::parse_kalibr_camchain (camera/calibration.hpp), the reader of
// Kalibr camchain / camchain-imucam files. Invariants: both cameras valid (see
// fuzz_calibration_common.hpp), a rigid finite cam1_T_cam0; a failure says why in a diagnostic
// naming the file and a line of the input.
#include "fuzz_calibration_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace quadnav;
  static const std::string name = "camchain.yaml";
  const std::string_view text = quadnav_fuzz::as_text(data, size);
  std::string diag;
  const auto st = camera::parse_kalibr_camchain(text, name, &diag);
  if (st.has_value()) {
    quadnav_fuzz::check_camera(st->cam0);
    quadnav_fuzz::check_camera(st->cam1);
    QUADNAV_FUZZ_CHECK(quadnav_fuzz::is_rigid(st->cam1_T_cam0));
  } else {
    quadnav_fuzz::check_failure(st.error(), diag, name, quadnav_fuzz::yaml_lines(text));
  }
  return 0;
}
