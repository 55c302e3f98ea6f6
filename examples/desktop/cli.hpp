// The quadnav command-line tool: a registry of subcommands and a small argument parser.
// Each subcommand lives in its own cmd_<name>.cpp and registers itself with QUADNAV_COMMAND.
#pragma once

#include <cstdio>
#include <cstdlib>
#include <map>
#include <string>
#include <vector>

namespace quadnav_cli {

using command_fn = int (*)(int argc, char** argv);  // argv[0] is the subcommand's name

struct command_info {
  const char* name;
  const char* summary;
  command_fn run;
};

inline std::map<std::string, command_info>& registry() {
  static std::map<std::string, command_info> commands;
  return commands;
}

struct registrar {
  registrar(const char* name, const char* summary, command_fn fn) {
    registry()[name] = command_info{name, summary, fn};
  }
};

/// Parsed arguments: `--flag`, `--key value` and positionals. Unknown options are errors.
class args {
 public:
  /// `value_options`: options that take a value; `flag_options`: options that do not.
  args(int argc, char** argv, std::vector<std::string> value_options,
       std::vector<std::string> flag_options)
      : values_allowed_(std::move(value_options)), flags_allowed_(std::move(flag_options)) {
    for (int i = 1; i < argc; ++i) {
      std::string a = argv[i];
      if (a == "--help" || a == "-h") {
        help_ = true;
        continue;
      }
      if (a.size() > 2 && a.compare(0, 2, "--") == 0) {
        std::string key = a.substr(2);
        std::string value;
        const auto eq = key.find('=');
        bool has_inline = eq != std::string::npos;
        if (has_inline) {
          value = key.substr(eq + 1);
          key = key.substr(0, eq);
        }
        if (contains(flags_allowed_, key) && !has_inline) {
          flags_.push_back(key);
        } else if (contains(values_allowed_, key)) {
          if (!has_inline) {
            if (i + 1 >= argc) {
              error_ = "option --" + key + " needs a value";
              return;
            }
            value = argv[++i];
          }
          values_[key] = value;
        } else {
          error_ = "unknown option --" + key;
          return;
        }
      } else {
        positional_.push_back(a);
      }
    }
  }

  bool help() const { return help_; }
  const std::string& error() const { return error_; }
  bool ok() const { return error_.empty(); }
  bool flag(const std::string& k) const { return contains(flags_, k); }
  bool has(const std::string& k) const { return values_.count(k) != 0; }
  std::string get(const std::string& k, const std::string& fallback = "") const {
    auto it = values_.find(k);
    return it == values_.end() ? fallback : it->second;
  }
  /// Integer option; sets an error (and returns the fallback) when the value is not an integer
  /// in [lo, hi].
  long get_int(const std::string& k, long fallback, long lo, long hi) {
    if (!has(k)) return fallback;
    const std::string s = get(k);
    char* end = nullptr;
    long v = std::strtol(s.c_str(), &end, 10);
    if (s.empty() || *end != '\0' || v < lo || v > hi) {
      error_ = "--" + k + " expects an integer in [" + std::to_string(lo) + ", " +
               std::to_string(hi) + "], got '" + s + "'";
      return fallback;
    }
    return v;
  }
  double get_double(const std::string& k, double fallback, double lo, double hi) {
    if (!has(k)) return fallback;
    const std::string s = get(k);
    char* end = nullptr;
    double v = std::strtod(s.c_str(), &end);
    if (s.empty() || *end != '\0' || !(v >= lo && v <= hi)) {
      error_ = "--" + k + " expects a number in [" + std::to_string(lo) + ", " +
               std::to_string(hi) + "], got '" + s + "'";
      return fallback;
    }
    return v;
  }
  void fail(const std::string& message) { error_ = message; }
  const std::vector<std::string>& positional() const { return positional_; }

 private:
  static bool contains(const std::vector<std::string>& v, const std::string& s) {
    for (const auto& x : v)
      if (x == s) return true;
    return false;
  }
  std::vector<std::string> values_allowed_, flags_allowed_;
  std::map<std::string, std::string> values_;
  std::vector<std::string> flags_, positional_;
  std::string error_;
  bool help_ = false;
};

/// Prints `usage` to stdout for --help (exit 0) or the error and the usage to stderr (exit 2).
/// Returns -1 when the command should go on.
inline int handle_help_and_errors(const args& a, const char* usage) {
  if (a.help()) {
    std::fputs(usage, stdout);
    return 0;
  }
  if (!a.ok()) {
    std::fprintf(stderr, "error: %s\n\n%s", a.error().c_str(), usage);
    return 2;
  }
  return -1;
}

}  // namespace quadnav_cli

#define QUADNAV_CLI_CONCAT2(a, b) a##b
#define QUADNAV_CLI_CONCAT(a, b) QUADNAV_CLI_CONCAT2(a, b)
/// Registers `fn` as the subcommand `name`.
#define QUADNAV_COMMAND(name, summary, fn)                                                        \
  static const ::quadnav_cli::registrar QUADNAV_CLI_CONCAT(quadnav_cmd_, __LINE__)(name, summary, \
                                                                                   fn)
