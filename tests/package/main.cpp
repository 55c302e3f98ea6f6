// Built through find_package(quadnav): includes the umbrella header and runs a little of it.
#include <cstdio>

#include "quadnav/quadnav.hpp"

int main() {
  quadnav::gray8_image img(16, 4);
  for (int y = 0; y < img.height(); ++y)
    for (int x = 0; x < img.width(); ++x) img(x, y) = static_cast<unsigned char>(x * 8);
  const bool ok = img.cview().validate().ok();
  std::printf("quadnav %s (%s): %s\n", quadnav::version_string(),
              quadnav::simd::best_backend_name(), ok ? "ok" : "fail");
  return ok ? 0 : 1;
}
