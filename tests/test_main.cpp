// doctest's runner plus a counting global allocator: tests assert that per-frame and per-sample
// paths allocate nothing by reading the counter around a call (see test_support.hpp).
// Exit status: doctest's (non-zero when an assertion failed); else QUADNAV_TEST_SKIP_EXIT_CODE
// when a case stopped early for missing optional data (QUADNAV_REQUIRE_DATA), so that ctest
// lists the binary as skipped instead of passed; else 0.
#define DOCTEST_CONFIG_IMPLEMENT
#include <doctest/doctest.h>

#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <new>
#include <string>
#include <vector>

#include "test_support.hpp"

#ifndef QUADNAV_TEST_SKIP_EXIT_CODE
#define QUADNAV_TEST_SKIP_EXIT_CODE 77
#endif

namespace quadnav_test {
std::atomic<long long> g_allocations{0};

namespace {
struct skip_record {
  std::string test_case, missing;
};
std::vector<skip_record>& skips() {
  static std::vector<skip_record> s;
  return s;
}
const doctest::TestCaseData* g_current_case = nullptr;

// Remembers which case runs, for note_skipped; prints nothing.
struct current_case_listener : doctest::IReporter {
  explicit current_case_listener(const doctest::ContextOptions&) {}
  void report_query(const doctest::QueryData&) override {}
  void test_run_start() override {}
  void test_run_end(const doctest::TestRunStats&) override {}
  void test_case_start(const doctest::TestCaseData& d) override { g_current_case = &d; }
  void test_case_reenter(const doctest::TestCaseData&) override {}
  void test_case_end(const doctest::CurrentTestCaseStats&) override {}
  void test_case_exception(const doctest::TestCaseException&) override {}
  void subcase_start(const doctest::SubcaseSignature&) override {}
  void subcase_end() override {}
  void log_assert(const doctest::AssertData&) override {}
  void log_message(const doctest::MessageData&) override {}
  void test_case_skipped(const doctest::TestCaseData&) override {}
};
}  // namespace

void note_skipped(const std::string& missing) {
  skips().push_back({g_current_case != nullptr ? g_current_case->m_name : "?", missing});
}
}  // namespace quadnav_test

DOCTEST_REGISTER_LISTENER("quadnav_current_case", 1, quadnav_test::current_case_listener);

int main(int argc, char** argv) {
  doctest::Context context(argc, argv);
  const int rc = context.run();
  if (context.shouldExit()) return rc;
  const auto& s = quadnav_test::skips();
  for (const auto& r : s)
    std::printf("quadnav-test: SKIPPED \"%s\": optional data not found: %s\n", r.test_case.c_str(),
                r.missing.c_str());
  if (rc == 0 && !s.empty()) {
    std::printf("quadnav-test: %zu test case(s) skipped, none failed: exit code %d (skipped)\n",
                s.size(), QUADNAV_TEST_SKIP_EXIT_CODE);
    return QUADNAV_TEST_SKIP_EXIT_CODE;
  }
  return rc;
}

namespace {
void* counted_alloc(std::size_t n) {
  quadnav_test::g_allocations.fetch_add(1, std::memory_order_relaxed);
  void* p = std::malloc(n == 0 ? 1 : n);
  if (p == nullptr) std::abort();
  return p;
}
void* counted_aligned_alloc(std::size_t n, std::size_t a) {
  quadnav_test::g_allocations.fetch_add(1, std::memory_order_relaxed);
  std::size_t size = (n + a - 1) / a * a;
  void* p = std::aligned_alloc(a, size == 0 ? a : size);
  if (p == nullptr) std::abort();
  return p;
}
}  // namespace

void* operator new(std::size_t n) { return counted_alloc(n); }
void* operator new[](std::size_t n) { return counted_alloc(n); }
void* operator new(std::size_t n, const std::nothrow_t&) noexcept { return counted_alloc(n); }
void* operator new[](std::size_t n, const std::nothrow_t&) noexcept { return counted_alloc(n); }
void* operator new(std::size_t n, std::align_val_t a) {
  return counted_aligned_alloc(n, static_cast<std::size_t>(a));
}
void* operator new[](std::size_t n, std::align_val_t a) {
  return counted_aligned_alloc(n, static_cast<std::size_t>(a));
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
