// libFuzzer target: quadnav_cli::args (examples/desktop/cli.hpp), the command-line parser of the
// `quadnav` tool. The input is the argument list, one argument per '\0'-separated piece
// (argv[0] is the subcommand). Invariants: an error is a non-empty sentence naming an option;
// numeric getters return their fallback or a value in range; positionals are never options.
#include <cmath>
#include <string>
#include <vector>

#include "cli.hpp"
#include "fuzz_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text = quadnav_fuzz::as_text(data, size);
  std::vector<std::string> pieces{"simulate"};
  std::size_t pos = 0;
  while (pos <= text.size() && pieces.size() < 64) {
    std::size_t end = text.find('\0', pos);
    if (end == std::string_view::npos) end = text.size();
    pieces.emplace_back(text.substr(pos, end - pos));
    pos = end + 1;
  }
  std::vector<char*> argv;
  for (std::string& p : pieces) argv.push_back(p.data());
  argv.push_back(nullptr);
  quadnav_cli::args a(static_cast<int>(pieces.size()), argv.data(),
                      {"route", "seconds", "seed", "dark", "out"}, {"open", "plot"});
  if (!a.ok()) {
    QUADNAV_FUZZ_CHECK(a.error().find("--") != std::string::npos);
    return 0;
  }
  for (const std::string& p : a.positional()) {
    QUADNAV_FUZZ_CHECK(p != "--help" && p != "-h");
    QUADNAV_FUZZ_CHECK(p.size() <= 2 || p.compare(0, 2, "--") != 0);
  }
  QUADNAV_FUZZ_CHECK(a.positional().size() < pieces.size());
  const long seed = a.get_int("seed", 1, 0, 2147483647L);
  QUADNAV_FUZZ_CHECK(seed >= 0 && seed <= 2147483647L);
  const double secs = a.get_double("seconds", 120.0, 0.1, 36000.0);
  QUADNAV_FUZZ_CHECK(secs >= 0.1 && secs <= 36000.0);
  if (!a.ok()) QUADNAV_FUZZ_CHECK(a.error().compare(0, 2, "--") == 0);
  (void)a.flag("open");
  (void)a.get("out");
  return 0;
}
