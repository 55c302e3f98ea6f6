/// @file
/// A small YAML subset reader for calibration files (set-up time only; allocates).
///
/// It reads what EuRoC `sensor.yaml` and Kalibr camchain files contain: an optional `%YAML`
/// directive and `---`, `#` comments, block maps nested by indentation, block sequences
/// (`- item`), flow sequences (`[a, b, [c, d]]`, also spread over several lines), plain and
/// quoted scalars, and `!!tags` (ignored). Anchors, aliases, multi-line strings and flow maps are
/// not supported and are reported as errors, and so is nesting deeper than 64 levels (block or
/// flow; calibration files nest 3, and the parser recurses). Every node keeps its 1-based source
/// line so that readers can name the line of a bad value.
#pragma once

#include <cstddef>
#include <cstdlib>
#include <string>
#include <utility>
#include <vector>

#include "quadnav/core/status.hpp"

namespace quadnav::camera::detail {

struct yaml_node {
  enum class kind_t : unsigned char { null, scalar, sequence, map };
  kind_t kind = kind_t::null;
  int line = 0;
  std::string value;                                       // scalar
  std::vector<yaml_node> items;                            // sequence
  std::vector<std::pair<std::string, yaml_node>> members;  // map, in file order

  bool is_map() const noexcept { return kind == kind_t::map; }
  bool is_sequence() const noexcept { return kind == kind_t::sequence; }
  bool is_scalar() const noexcept { return kind == kind_t::scalar; }
  /// The member `key` of a map, or nullptr.
  const yaml_node* find(const std::string& key) const noexcept {
    if (kind != kind_t::map) return nullptr;
    for (const auto& m : members)
      if (m.first == key) return &m.second;
    return nullptr;
  }
};

/// Error detail of a parse: the line and a sentence.
struct yaml_error {
  int line = 0;
  std::string message;
};

class yaml_parser {
 public:
  /// The deepest nesting of blocks, and of flow sequences within one value, that parses.
  static constexpr int k_max_depth = 64;

  /// Parses `text`; on failure returns parse_error and fills `err`.
  status parse(const std::string& text, yaml_node& root, yaml_error& err) {
    lines_.clear();
    QUADNAV_TRY(split(text, err));
    std::size_t i = 0;
    yaml_node node;
    if (lines_.empty()) {
      node.kind = yaml_node::kind_t::map;
      node.line = 1;
    } else {
      QUADNAV_TRY(parse_block(i, lines_[0].indent, node, err));
      if (i != lines_.size()) {
        return fail(err, lines_[i].number, "unexpected indentation");
      }
    }
    root = std::move(node);
    return status::success();
  }

 private:
  struct line_t {
    int indent;
    int number;
    std::string text;  // without indentation and comment, right-trimmed
  };

  static status fail(yaml_error& err, int line, std::string message) {
    err.line = line;
    err.message = std::move(message);
    return status(errc::parse_error, "malformed YAML");
  }

  static std::string trim(const std::string& s) {
    std::size_t b = 0, e = s.size();
    while (b < e && (s[b] == ' ' || s[b] == '\t' || s[b] == '\r')) ++b;
    while (e > b && (s[e - 1] == ' ' || s[e - 1] == '\t' || s[e - 1] == '\r')) --e;
    return s.substr(b, e - b);
  }

  /// Removes a comment: '#' at the start or after a blank, outside quotes.
  static std::string strip_comment(const std::string& s) {
    char quote = 0;
    for (std::size_t i = 0; i < s.size(); ++i) {
      const char c = s[i];
      if (quote != 0) {
        if (c == quote) quote = 0;
      } else if (c == '"' || c == '\'') {
        quote = c;
      } else if (c == '#' && (i == 0 || s[i - 1] == ' ' || s[i - 1] == '\t')) {
        return s.substr(0, i);
      }
    }
    return s;
  }

  static int bracket_balance(const std::string& s) {
    int depth = 0;
    char quote = 0;
    for (char c : s) {
      if (quote != 0) {
        if (c == quote) quote = 0;
      } else if (c == '"' || c == '\'') {
        quote = c;
      } else if (c == '[' || c == '{') {
        ++depth;
      } else if (c == ']' || c == '}') {
        --depth;
      }
    }
    return depth;
  }

  status split(const std::string& text, yaml_error& err) {
    std::size_t pos = 0;
    int number = 0;
    int open_depth = 0;
    while (pos <= text.size()) {
      std::size_t end = text.find('\n', pos);
      if (end == std::string::npos) end = text.size();
      std::string raw = text.substr(pos, end - pos);
      pos = end + 1;
      ++number;
      const std::size_t first = raw.find_first_not_of(' ');
      if (open_depth == 0 && first != std::string::npos && raw[first] == '\t' &&
          !trim(raw).empty()) {
        return fail(err, number, "tab used for indentation");
      }
      std::string body = strip_comment(raw);
      const std::string t = trim(body);
      if (open_depth > 0) {  // continuation of a flow sequence
        if (!t.empty()) lines_.back().text += " " + t;
        open_depth += bracket_balance(t);
        if (open_depth < 0) return fail(err, number, "unbalanced ']'");
        if (end == text.size()) break;
        continue;
      }
      if (t.empty() || t[0] == '%' || t == "---" || t == "...") {
        if (end == text.size()) break;
        continue;
      }
      const int indent = static_cast<int>(body.find_first_not_of(' '));
      lines_.push_back(line_t{indent, number, t});
      open_depth = bracket_balance(t);
      if (open_depth < 0) return fail(err, number, "unbalanced ']'");
      if (end == text.size()) break;
    }
    if (open_depth > 0) {
      return fail(err, lines_.back().number, "a '[' is never closed");
    }
    return status::success();
  }

  static bool is_seq_item(const std::string& t) { return t == "-" || t.rfind("- ", 0) == 0; }

  /// Position of the ':' that ends a map key (followed by a blank or the end), or npos.
  static std::size_t key_colon(const std::string& t) {
    char quote = 0;
    for (std::size_t i = 0; i < t.size(); ++i) {
      const char c = t[i];
      if (quote != 0) {
        if (c == quote) quote = 0;
      } else if (c == '"' || c == '\'') {
        quote = c;
      } else if (c == '[' || c == '{') {
        return std::string::npos;
      } else if (c == ':' && (i + 1 == t.size() || t[i + 1] == ' ')) {
        return i;
      }
    }
    return std::string::npos;
  }

  static std::string unquote(const std::string& s) {
    if (s.size() >= 2 && (s.front() == '"' || s.front() == '\'') && s.back() == s.front()) {
      return s.substr(1, s.size() - 2);
    }
    return s;
  }

  static std::string strip_tag(const std::string& s) {
    std::string t = s;
    while (!t.empty() && t[0] == '!') {
      const std::size_t sp = t.find(' ');
      t = sp == std::string::npos ? std::string() : trim(t.substr(sp + 1));
    }
    return t;
  }

  /// Parses an inline value (scalar or flow sequence).
  static status parse_inline(const std::string& text, int line, yaml_node& out, yaml_error& err) {
    const std::string t = strip_tag(trim(text));
    out.line = line;
    if (t.empty()) {
      out.kind = yaml_node::kind_t::null;
      return status::success();
    }
    if (t[0] == '{') return fail(err, line, "flow maps are not supported");
    if (t[0] == '&' || t[0] == '*') return fail(err, line, "anchors and aliases are not supported");
    if (t[0] == '|' || t[0] == '>') return fail(err, line, "block scalars are not supported");
    if (t[0] != '[') {
      if (t.find(" [") != std::string::npos || t.back() == ']') {
        return fail(err, line, "unexpected ']' in a scalar");
      }
      out.kind = yaml_node::kind_t::scalar;
      out.value = unquote(t);
      return status::success();
    }
    std::size_t pos = 0;
    QUADNAV_TRY(parse_flow(t, pos, line, out, err));
    while (pos < t.size() && t[pos] == ' ') ++pos;
    if (pos != t.size()) return fail(err, line, "text after the closing ']'");
    return status::success();
  }

  static status parse_flow(const std::string& t, std::size_t& pos, int line, yaml_node& out,
                           yaml_error& err, int depth = 1) {
    // t[pos] == '['
    if (depth > k_max_depth) {
      return fail(err, line,
                  "flow sequences nested deeper than " + std::to_string(k_max_depth) + " levels");
    }
    out.kind = yaml_node::kind_t::sequence;
    out.line = line;
    ++pos;
    bool expect_item = true;
    while (true) {
      while (pos < t.size() && t[pos] == ' ') ++pos;
      if (pos >= t.size()) return fail(err, line, "a '[' is never closed");
      const char c = t[pos];
      if (c == ']') {
        if (expect_item && !out.items.empty()) return fail(err, line, "empty item before ']'");
        ++pos;
        return status::success();
      }
      if (!expect_item) {
        if (c != ',') return fail(err, line, "expected ',' or ']' in a flow sequence");
        ++pos;
        expect_item = true;
        continue;
      }
      yaml_node item;
      if (c == '[') {
        QUADNAV_TRY(parse_flow(t, pos, line, item, err, depth + 1));
      } else if (c == ',') {
        return fail(err, line, "empty item in a flow sequence");
      } else if (c == '{') {
        return fail(err, line, "flow maps are not supported");
      } else {
        std::size_t e = pos;
        char quote = (c == '"' || c == '\'') ? c : 0;
        if (quote != 0) {
          e = t.find(quote, pos + 1);
          if (e == std::string::npos) return fail(err, line, "unterminated quote");
          ++e;
        } else {
          while (e < t.size() && t[e] != ',' && t[e] != ']' && t[e] != '[') ++e;
          if (e < t.size() && t[e] == '[') return fail(err, line, "unexpected '['");
        }
        item.kind = yaml_node::kind_t::scalar;
        item.line = line;
        item.value = unquote(trim(t.substr(pos, e - pos)));
        pos = e;
      }
      out.items.push_back(std::move(item));
      expect_item = false;
    }
  }

  /// Parses the block starting at lines_[i] whose lines have indentation `indent`.
  status parse_block(std::size_t& i, int indent, yaml_node& out, yaml_error& err, int depth = 1) {
    out.line = lines_[i].number;
    if (depth > k_max_depth) {
      return fail(err, lines_[i].number,
                  "blocks nested deeper than " + std::to_string(k_max_depth) + " levels");
    }
    if (is_seq_item(lines_[i].text)) {
      out.kind = yaml_node::kind_t::sequence;
      while (i < lines_.size() && lines_[i].indent == indent && is_seq_item(lines_[i].text)) {
        const line_t& l = lines_[i];
        const std::string rest = l.text.size() > 1 ? trim(l.text.substr(1)) : std::string();
        yaml_node item;
        ++i;
        if (rest.empty()) {
          if (i < lines_.size() && lines_[i].indent > indent) {
            QUADNAV_TRY(parse_block(i, lines_[i].indent, item, err, depth + 1));
          } else {
            item.kind = yaml_node::kind_t::null;
            item.line = l.number;
          }
        } else if (key_colon(rest) != std::string::npos) {
          return fail(err, l.number, "maps inside block sequences are not supported");
        } else {
          QUADNAV_TRY(parse_inline(rest, l.number, item, err));
        }
        out.items.push_back(std::move(item));
      }
      if (i < lines_.size() && lines_[i].indent > indent) {
        return fail(err, lines_[i].number, "unexpected indentation");
      }
      return status::success();
    }
    out.kind = yaml_node::kind_t::map;
    while (i < lines_.size() && lines_[i].indent == indent) {
      const line_t& l = lines_[i];
      if (is_seq_item(l.text)) return fail(err, l.number, "a sequence item inside a map");
      const std::size_t colon = key_colon(l.text);
      if (colon == std::string::npos) return fail(err, l.number, "expected 'key: value'");
      const std::string key = unquote(trim(l.text.substr(0, colon)));
      if (key.empty()) return fail(err, l.number, "empty key");
      if (out.find(key) != nullptr) return fail(err, l.number, "duplicate key '" + key + "'");
      const std::string rest = trim(l.text.substr(colon + 1));
      const int number = l.number;
      yaml_node value;
      ++i;
      if (strip_tag(rest).empty()) {
        if (i < lines_.size() && (lines_[i].indent > indent ||
                                  (lines_[i].indent == indent && is_seq_item(lines_[i].text)))) {
          QUADNAV_TRY(parse_block(i, lines_[i].indent, value, err, depth + 1));
        } else {
          value.kind = yaml_node::kind_t::null;
          value.line = number;
        }
      } else {
        QUADNAV_TRY(parse_inline(rest, number, value, err));
      }
      out.members.emplace_back(key, std::move(value));
    }
    if (i < lines_.size() && lines_[i].indent > indent) {
      return fail(err, lines_[i].number, "unexpected indentation");
    }
    return status::success();
  }

  std::vector<line_t> lines_;
};

/// Parses a scalar node as a finite double (whole token).
inline bool to_double(const yaml_node& n, double& out) {
  if (!n.is_scalar() || n.value.empty()) return false;
  const char* s = n.value.c_str();
  char* end = nullptr;
  const double v = std::strtod(s, &end);
  if (end == s || *end != '\0' || !(v == v) || v > 1e300 || v < -1e300) return false;
  out = v;
  return true;
}

}  // namespace quadnav::camera::detail
