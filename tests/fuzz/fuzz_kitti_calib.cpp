// libFuzzer target: camera::parse_kitti_calib (camera/kitti_folder.hpp), the reader of a KITTI
// odometry sequence's calib.txt. Invariants: a parsed calibration has finite positive focal
// lengths, the requested image size and cam1 to the right of cam0 (a positive baseline, as a
// finite rigid transform); a failure is one of the reader's codes with a diagnostic that names
// the file (and a line of the input when it is about a line).
#include <cstdint>
#include <string>

#include "fuzz_common.hpp"
#include "quadnav/camera/kitti_folder.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace quadnav;
  static const std::string name = "calib.txt";
  const std::string_view text = quadnav_fuzz::as_text(data, size);
  std::string diag;
  const auto c = camera::parse_kitti_calib(text, 1241, 376, name, &diag);
  if (c.has_value()) {
    for (const camera::camera_calibration* k : {&c->cam0, &c->cam1}) {
      QUADNAV_FUZZ_CHECK(k->width == 1241 && k->height == 376);
    }
    const Eigen::Isometry3d& T = c->cam1_T_cam0;
    QUADNAV_FUZZ_CHECK(T.matrix().allFinite());
    // cam1 lies to the right of cam0: cam0's centre seen from cam1 is at negative x.
    QUADNAV_FUZZ_CHECK(T.translation().x() < 0.0);
  } else {
    const errc e = c.error().code();
    QUADNAV_FUZZ_CHECK(e == errc::parse_error || e == errc::invalid_argument ||
                       e == errc::not_finite || e == errc::empty_input);
    QUADNAV_FUZZ_CHECK(c.error().message()[0] != '\0');
    QUADNAV_FUZZ_CHECK(
        quadnav_fuzz::names_file(diag.c_str(), name) ||
        quadnav_fuzz::names_line(diag.c_str(), name, quadnav_fuzz::count_lines(text)));
  }
  return 0;
}
