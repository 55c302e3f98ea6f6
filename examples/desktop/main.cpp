// quadnav: the command-line front end of the library. `quadnav --help` lists the subcommands;
// `quadnav <command> --help` describes each.
#include <cstdio>
#include <cstring>
#include <string>

#include "cli.hpp"
#include "quadnav/simd/backend.hpp"
#include "quadnav/version.hpp"

namespace {
void print_usage(std::FILE* out) {
  std::fprintf(out,
               "quadnav %s: localisation toolkit for quadruped robots (SIMD backend: %s)\n\n"
               "usage: quadnav <command> [options]   (quadnav <command> --help for details)\n\n"
               "commands:\n",
               quadnav::version_string(), quadnav::simd::best_backend_name());
  for (const auto& [name, info] : quadnav_cli::registry())
    std::fprintf(out, "  %-12s %s\n", name.c_str(), info.summary);
}
}  // namespace

int main(int argc, char** argv) {
  if (argc < 2 || std::strcmp(argv[1], "--help") == 0 || std::strcmp(argv[1], "-h") == 0 ||
      std::strcmp(argv[1], "help") == 0) {
    print_usage(stdout);
    return argc < 2 ? 2 : 0;
  }
  if (std::strcmp(argv[1], "--version") == 0) {
    std::printf("quadnav %s (SIMD backend: %s; compiled backends: %s)\n", quadnav::version_string(),
                quadnav::simd::best_backend_name(), quadnav::simd::compiled_backends());
    return 0;
  }
  auto& reg = quadnav_cli::registry();
  auto it = reg.find(argv[1]);
  if (it == reg.end()) {
    std::fprintf(stderr, "error: unknown command '%s'\n\n", argv[1]);
    print_usage(stderr);
    return 2;
  }
  return it->second.run(argc - 1, argv + 1);
}
