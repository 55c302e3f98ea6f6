// libFuzzer target: camera::parse_kitti_times (camera/kitti_folder.hpp), the reader of a KITTI
// odometry sequence's times.txt. Invariants: the times are finite, non-negative and strictly
// increasing, at most one per line; a failure is one of the reader's codes with a diagnostic
// that names the file (and a line of the input when it is about a line).
#include <cmath>
#include <cstdint>
#include <string>

#include "fuzz_common.hpp"
#include "quadnav/camera/kitti_folder.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace quadnav;
  static const std::string name = "times.txt";
  const std::string_view text = quadnav_fuzz::as_text(data, size);
  std::string diag;
  const auto t = camera::parse_kitti_times(text, name, &diag);
  if (t.has_value()) {
    QUADNAV_FUZZ_CHECK(!t->empty());
    QUADNAV_FUZZ_CHECK(t->size() <= quadnav_fuzz::count_lines(text));
    for (std::size_t i = 0; i < t->size(); ++i) {
      QUADNAV_FUZZ_CHECK(std::isfinite((*t)[i]) && (*t)[i] >= 0.0);
      if (i > 0) QUADNAV_FUZZ_CHECK((*t)[i] > (*t)[i - 1]);
    }
  } else {
    const errc e = t.error().code();
    QUADNAV_FUZZ_CHECK(e == errc::parse_error || e == errc::invalid_argument ||
                       e == errc::out_of_order || e == errc::empty_input);
    QUADNAV_FUZZ_CHECK(t.error().message()[0] != '\0');
    QUADNAV_FUZZ_CHECK(
        quadnav_fuzz::names_file(diag.c_str(), name) ||
        quadnav_fuzz::names_line(diag.c_str(), name, quadnav_fuzz::count_lines(text)));
  }
  return 0;
}
