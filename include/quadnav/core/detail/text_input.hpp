/// @file
/// Text input shared by the file readers, so that each reader has one parser with two sources:
/// a file on disk and bytes in memory (the in-memory entry points `parse_*`, which the fuzz
/// targets of tests/fuzz call).
/// - `read_whole_file`: a file's bytes into a string (the readers that allocate anyway);
/// - `file_lines` / `memory_lines`: `gets(buf, n)` with the exact semantics of `std::fgets`
///   (at most n - 1 bytes, up to and including a '\n', then a '\0'), for the readers that work
///   in a fixed buffer and allocate nothing;
/// - `next_line`: the '\n'-separated lines of bytes in memory into a string (the readers that
///   parse a `std::string_view`).
#pragma once

#include <cstddef>
#include <cstdio>
#include <cstring>
#include <string>
#include <string_view>

namespace quadnav::detail {

/// The line of `text` that starts at `pos` into `line`, without its '\n' (embedded '\0' bytes
/// are copied too), and `pos` past it. False, changing nothing, when `pos` is at the end.
inline bool next_line(std::string_view text, std::size_t& pos, std::string& line) {
  if (pos >= text.size()) return false;
  std::size_t end = text.find('\n', pos);
  if (end == std::string_view::npos) end = text.size();
  line.assign(text.data() + pos, end - pos);
  pos = end + 1;
  return true;
}

/// Reads all of `path` into `out` (binary). False when it cannot be opened or read; `out` is
/// then unspecified.
inline bool read_whole_file(const char* path, std::string& out) {
  std::FILE* f = std::fopen(path, "rb");
  if (f == nullptr) return false;
  out.clear();
  char buf[65536];
  std::size_t n = 0;
  while ((n = std::fread(buf, 1, sizeof buf, f)) > 0) out.append(buf, n);
  const bool bad = std::ferror(f) != 0;
  std::fclose(f);
  return !bad;
}

/// Lines of an open FILE, fgets-style.
class file_lines {
 public:
  explicit file_lines(std::FILE* f) noexcept : f_(f) {}
  bool gets(char* buf, int n) noexcept { return std::fgets(buf, n, f_) != nullptr; }

 private:
  std::FILE* f_;
};

/// Lines of bytes in memory, with fgets's semantics (embedded '\0' bytes are copied too).
class memory_lines {
 public:
  explicit memory_lines(std::string_view text) noexcept : text_(text) {}
  bool gets(char* buf, int n) noexcept {
    if (n <= 0 || pos_ >= text_.size()) return false;
    const std::size_t cap = static_cast<std::size_t>(n - 1);
    std::size_t len = 0;
    while (len < cap && pos_ + len < text_.size()) {
      if (text_[pos_ + len++] == '\n') break;
    }
    std::memcpy(buf, text_.data() + pos_, len);
    buf[len] = '\0';
    pos_ += len;
    return true;
  }

 private:
  std::string_view text_;
  std::size_t pos_ = 0;
};

}  // namespace quadnav::detail
