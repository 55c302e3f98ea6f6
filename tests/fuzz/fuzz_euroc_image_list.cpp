// libFuzzer target: camera::detail::parse_image_list (camera/euroc_folder.hpp), the reader of an
// EuRoC folder's index files (mav0/camN/data.csv). Invariants: rows = distinct timestamps +
// duplicates, timestamps non-negative, every file name non-empty; a failure is a parse_error
// whose diagnostic names the file and a line of the input.
#include <cstdint>
#include <map>
#include <string>

#include "fuzz_common.hpp"
#include "quadnav/camera/euroc_folder.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace quadnav;
  static const std::string name = "data.csv";
  const std::string_view text = quadnav_fuzz::as_text(data, size);
  std::map<std::int64_t, std::string> list;
  std::size_t rows = 0, duplicates = 0;
  std::string diag;
  const status s = camera::detail::parse_image_list(text, name, list, rows, duplicates, &diag);
  if (s.ok()) {
    QUADNAV_FUZZ_CHECK(rows == list.size() + duplicates);
    QUADNAV_FUZZ_CHECK(rows <= quadnav_fuzz::count_lines(text));
    for (const auto& [t, file] : list) {
      QUADNAV_FUZZ_CHECK(t >= 0);
      QUADNAV_FUZZ_CHECK(!file.empty());
    }
  } else {
    QUADNAV_FUZZ_CHECK(s.code() == errc::parse_error && s.message()[0] != '\0');
    QUADNAV_FUZZ_CHECK(
        quadnav_fuzz::names_line(diag.c_str(), name, quadnav_fuzz::count_lines(text)));
  }
  return 0;
}
