// libFuzzer target: sim::parse_route_points (sim/patrol_io.hpp), the reader of the route files
// `quadnav simulate --route FILE` takes. Invariants: a route read has at least two waypoints, at
// most one a line, all finite; a failure names the file (and a line of the input when it is
// about a line).
#include <cstring>

#include "fuzz_common.hpp"
#include "quadnav/sim/patrol_io.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace quadnav;
  static const std::string name = "route.txt";
  const std::string_view text = quadnav_fuzz::as_text(data, size);
  metrics::error_text err;
  const auto r = sim::parse_route_points(text, name, &err);
  if (r.has_value()) {
    QUADNAV_FUZZ_CHECK(r->size() >= 2);
    QUADNAV_FUZZ_CHECK(r->size() <= quadnav_fuzz::count_lines(text));
    for (const Eigen::Vector2d& p : *r) QUADNAV_FUZZ_CHECK(p.allFinite());
  } else {
    const errc e = r.error().code();
    QUADNAV_FUZZ_CHECK(e == errc::parse_error || e == errc::not_finite || e == errc::empty_input);
    QUADNAV_FUZZ_CHECK(std::strcmp(r.error().message(), err.c_str()) == 0);
    QUADNAV_FUZZ_CHECK(
        quadnav_fuzz::names_file(err.c_str(), name) ||
        quadnav_fuzz::names_line(err.c_str(), name, quadnav_fuzz::count_lines(text)));
  }
  return 0;
}
