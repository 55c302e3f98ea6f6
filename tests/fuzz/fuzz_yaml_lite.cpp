// libFuzzer target: camera::detail::yaml_parser (camera/detail/yaml_lite.hpp), the YAML subset
// reader under the calibration readers. Invariants: every node of a parsed tree carries a line
// of the input, map keys are non-empty and unique; a failure names a line of the input and says
// what is wrong.
#include <string>

#include "fuzz_common.hpp"
#include "quadnav/camera/detail/yaml_lite.hpp"

namespace {

using quadnav::camera::detail::yaml_node;

void check_node(const yaml_node& n, int max_line) {
  QUADNAV_FUZZ_CHECK(n.line >= 1 && n.line <= max_line);
  switch (n.kind) {
    case yaml_node::kind_t::null:
      QUADNAV_FUZZ_CHECK(n.items.empty() && n.members.empty());
      break;
    case yaml_node::kind_t::scalar:
      QUADNAV_FUZZ_CHECK(n.items.empty() && n.members.empty());
      break;
    case yaml_node::kind_t::sequence:
      QUADNAV_FUZZ_CHECK(n.members.empty());
      for (const yaml_node& i : n.items) check_node(i, max_line);
      break;
    case yaml_node::kind_t::map:
      QUADNAV_FUZZ_CHECK(n.items.empty());
      for (std::size_t k = 0; k < n.members.size(); ++k) {
        QUADNAV_FUZZ_CHECK(!n.members[k].first.empty());
        QUADNAV_FUZZ_CHECK(n.find(n.members[k].first) == &n.members[k].second);  // unique
        check_node(n.members[k].second, max_line);
      }
      break;
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace quadnav;
  const std::string text(reinterpret_cast<const char*>(data), size);
  // The parser numbers the text after a final '\n' as one more (empty) line.
  int max_line = 1;
  for (char c : text) max_line += c == '\n' ? 1 : 0;
  camera::detail::yaml_parser parser;
  yaml_node root;
  camera::detail::yaml_error err;
  const status s = parser.parse(text, root, err);
  if (s.ok()) {
    check_node(root, max_line);
  } else {
    QUADNAV_FUZZ_CHECK(s.code() == errc::parse_error);
    QUADNAV_FUZZ_CHECK(err.line >= 1 && err.line <= max_line);
    QUADNAV_FUZZ_CHECK(!err.message.empty());
  }
  return 0;
}
