// quadnav-test: scalar-twin
#include <doctest/doctest.h>

#include <csetjmp>
#include <cstring>
#include <string>

#include "quadnav/core/assert.hpp"
#include "quadnav/core/static_vector.hpp"
#include "quadnav/core/status.hpp"
#include "quadnav/image/view.hpp"
#include "quadnav/simd/backend.hpp"
#include "test_support.hpp"

using namespace quadnav;

TEST_SUITE("core") {
  TEST_CASE("status and expected carry codes and messages") {
    status ok;
    CHECK(ok.ok());
    CHECK(ok == errc::ok);
    status bad(errc::bad_stride, "stride too small");
    CHECK_FALSE(bad.ok());
    CHECK(bad.code() == errc::bad_stride);
    CHECK(std::strcmp(bad.message(), "stride too small") == 0);
    CHECK(std::strcmp(to_string(errc::not_positive_definite), "not_positive_definite") == 0);

    expected<int> v = 42;
    REQUIRE(v.has_value());
    CHECK(*v == 42);
    CHECK(v.error().ok());
    expected<int> e = status(errc::parse_error, "line 3: not a number");
    CHECK_FALSE(e.has_value());
    CHECK(e.error() == errc::parse_error);
    CHECK(e.value_or(-1) == -1);
    expected<int> copy = e;
    CHECK(copy.error() == errc::parse_error);
    copy = v;
    CHECK(*copy == 42);
  }

  TEST_CASE("static_vector never allocates and refuses to overflow") {
    quadnav_test::alloc_counter allocs;
    static_vector<int, 3> v;
    CHECK(v.push_back(1));
    CHECK(v.push_back(2));
    CHECK(v.emplace_back(3));
    CHECK(v.full());
    CHECK_FALSE(v.push_back(4));
    CHECK(v.size() == 3);
    CHECK(v[2] == 3);
    v.pop_back();
    CHECK(v.size() == 2);
    static_vector<int, 3> w = v;
    CHECK(w.size() == 2);
    CHECK(w[1] == 2);
    span<int> s = v.as_span();
    CHECK(s.size() == 2);
    v.clear();
    CHECK(v.empty());
    CHECK(allocs.count() == 0);
  }

  TEST_CASE("image_view validation names the fault") {
    std::uint8_t buf[64] = {};
    CHECK(const_gray8_view().validate() == errc::empty_input);
    CHECK(const_gray8_view(nullptr, 4, 4, 4).validate() == errc::null_pointer);
    CHECK(const_gray8_view(buf, 0, 4, 4).validate() == errc::empty_input);
    CHECK(const_gray8_view(buf, 8, 4, 7).validate() == errc::bad_stride);
    CHECK(const_gray8_view(buf, 8, 4, 8).validate(9, 1) == errc::bad_size);
    CHECK(const_gray8_view(buf, 8, 4, 8).validate().ok());
    std::uint16_t buf16[32] = {};
    CHECK(image_view<const std::uint16_t>(buf16, 4, 4, 9).validate() == errc::bad_stride);
    CHECK(image_view<const std::uint16_t>(buf16, 4, 4, 8).validate().ok());

    gray8_view v(buf, 8, 4, 16);
    v(3, 2) = 7;
    CHECK(buf[2 * 16 + 3] == 7);
    auto sub = v.sub(2, 1, 4, 2);
    CHECK(sub(1, 1) == 7);
    CHECK(overlaps(v, sub));
    CHECK_FALSE(same_pixels(v, sub));
    const_gray8_view c = v;
    CHECK(same_pixels(c, v));
  }

  TEST_CASE("guarded_image detects writes into the padding") {
    quadnav_test::guarded_image img(17, 5);
    img.fill_random(1);
    CHECK(img.guards_intact());
    auto v = img.view();
    v.row(2)[17] = 0;  // one past the row's end: inside the stride, outside the image
    CHECK_FALSE(img.guards_intact());
  }

  TEST_CASE("the backend list starts with the scalar reference") {
    using first = std::tuple_element_t<0, simd::all_backends>;
    CHECK(std::is_same_v<first, simd::scalar_t>);
#if QUADNAV_FORCE_SCALAR
    CHECK(std::tuple_size_v<simd::all_backends> == 1);
#endif
    MESSAGE("best backend: " << std::string(simd::best_backend_name())
                             << "; compiled: " << std::string(simd::compiled_backends()));
  }
}

namespace {
std::jmp_buf g_jump;
const char* g_last_message = nullptr;
[[noreturn]] void jumping_handler(const char*, int, const char*, const char* message) {
  g_last_message = message;
  std::longjmp(g_jump, 1);
}
}  // namespace

TEST_CASE("QUADNAV_ENSURE calls the replaceable handler") {
  failure_handler_t previous = set_failure_handler(&jumping_handler);
  volatile bool reached = false;
  if (setjmp(g_jump) == 0) {
    QUADNAV_ENSURE(1 + 1 == 3, "arithmetic is broken");
    reached = true;
  }
  set_failure_handler(previous);
  CHECK_FALSE(reached);
  REQUIRE(g_last_message != nullptr);
  CHECK(std::strcmp(g_last_message, "arithmetic is broken") == 0);
}
