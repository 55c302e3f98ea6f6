/// @file
/// Adaptive non-maximal suppression (Brown, Szeliski and Winder, "Multi-image matching using
/// multi-scale oriented patches", CVPR 2005, section 3): the suppression radius of a corner is
/// the distance to the nearest corner that is sufficiently stronger,
///   r_i = min_j |x_i - x_j|  over  f(x_i) < c_robust f(x_j),
/// and the corners with the largest radii are kept. Strong corners keep large radii wherever they
/// are, and a corner next to a clearly stronger one gets a small radius, so the kept set is
/// spread without forcing one corner into every region.
///
/// Own implementation: the corners are ordered by FAST score (counting sort, descending; ties in
/// the given order, row-major on the extractor's side), so the "sufficiently stronger" corners
/// of corner i are a prefix of that order; they are inserted into a uniform grid of 16-pixel
/// cells as the prefix grows, and the nearest one is found by searching rings of cells around
/// corner i until no closer one can exist. Only the k largest radii matter: the k best so far
/// are kept in a heap, and a corner's search stops at the first stronger corner within the
/// heap's smallest radius (the final k-th radius can only be larger), so the many weak corners
/// next to stronger ones cost one or two cells each. Fixed-capacity buffers sized by reserve();
/// select() allocates nothing.
#pragma once

#include <algorithm>
#include <cstdint>
#include <limits>
#include <vector>

#include "quadnav/features/detail/quadtree.hpp"

namespace quadnav::features::detail {

class anms {
 public:
  static constexpr int cell = 16;  ///< grid cell side in level pixels

  /// Reserves for up to `max_candidates` corners on levels up to `width` x `height`. Allocates.
  void reserve(std::size_t max_candidates, int width, int height) {
    if (order_.size() < max_candidates) {
      order_.assign(max_candidates, 0);
      r2_.assign(max_candidates, 0);
      next_.assign(max_candidates, -1);
      pick_.assign(max_candidates, 0);
      xy_.assign(max_candidates, point{0, 0});
    }
    const std::size_t g =
        static_cast<std::size_t>(width / cell + 2) * static_cast<std::size_t>(height / cell + 2);
    if (head_.size() < g) head_.assign(g, -1);
    max_w_ = std::max(max_w_, width);
    max_h_ = std::max(max_h_, height);
  }

  /// Chooses up to `k` of the candidates `c[idx[0..n)]` (FAST scores in [0, 255], positions in
  /// [0, w) x [0, h), w and h within the reserved size, n within the reserved capacity): the
  /// strongest `pool` of them by score (ties in idx order; pool <= 0 or >= n: all) enter ANMS,
  /// and the `k` with the largest suppression radii are written to `out` as candidate indices
  /// (radius ties to the stronger, then the earlier in idx). `robust` is c_robust in (0, 1]:
  /// corner j suppresses corner i when score_i < robust * score_j. Returns the count, min(k,
  /// pool). No allocation; deterministic.
  int select(const candidate* c, const int* idx, int n, int pool, int k, int w, int h, float robust,
             int* out) noexcept {
    if (n <= 0 || k <= 0) return 0;
    if (w > max_w_ || h > max_h_ || static_cast<std::size_t>(n) > order_.size()) return 0;
    // Counting sort by score, descending, stable.
    int count[257] = {};
    for (int i = 0; i < n; ++i) ++count[255 - (c[idx[i]].score & 255) + 1];
    for (int s = 1; s <= 256; ++s) count[s] += count[s - 1];
    for (int i = 0; i < n; ++i)
      order_[static_cast<std::size_t>(count[255 - (c[idx[i]].score & 255)]++)] = idx[i];
    const int m = pool > 0 ? std::min(pool, n) : n;
    if (k >= m) {
      std::copy(order_.begin(), order_.begin() + m, out);
      return m;
    }
    // stronger_[s]: the smallest score t with robust * t > s (t = 256: none).
    int stronger[256];
    for (int s = 0, t = 0; s < 256; ++s) {
      while (t < 256 && !(robust * static_cast<float>(t) > static_cast<float>(s))) ++t;
      stronger[s] = t;
    }
    const int gw = w / cell + 1, gh = h / cell + 1;
    std::fill(head_.begin(), head_.begin() + static_cast<std::ptrdiff_t>(gw) * gh, -1);
    for (int i = 0; i < m; ++i) {
      const candidate& ci = c[order_[static_cast<std::size_t>(i)]];
      xy_[static_cast<std::size_t>(i)] = {ci.x, ci.y};
    }
    // The k best so far by (radius desc, sorted position asc) in a heap whose root is the worst
    // of them. The final k-th radius is at least the root's, so a later corner (larger sorted
    // position) enters only with a larger radius than the root's: its search stops at the first
    // stronger corner within the root's radius.
    auto worse = [this](int a, int b) {  // heap order: a before b when a is better
      const std::int64_t ra = r2_[static_cast<std::size_t>(a)],
                         rb = r2_[static_cast<std::size_t>(b)];
      return ra != rb ? ra > rb : a < b;
    };
    constexpr std::int64_t inf = std::numeric_limits<std::int64_t>::max();
    int* heap = pick_.data();
    int size = 0, inserted = 0;
    for (int i = 0; i < m; ++i) {
      const int need = stronger[c[order_[static_cast<std::size_t>(i)]].score & 255];
      while (inserted < i && c[order_[static_cast<std::size_t>(inserted)]].score >= need) {
        const point q = xy_[static_cast<std::size_t>(inserted)];
        int& hd = head_[static_cast<std::size_t>((q.y / cell) * gw + q.x / cell)];
        next_[static_cast<std::size_t>(inserted)] = hd;
        hd = inserted;
        ++inserted;
      }
      const std::int64_t bound = size < k ? -1 : r2_[static_cast<std::size_t>(heap[0])];
      const std::int64_t r2 =
          inserted == 0 ? inf : nearest(xy_[static_cast<std::size_t>(i)], gw, gh, bound);
      r2_[static_cast<std::size_t>(i)] = r2;
      if (size < k) {
        heap[size++] = i;
        std::push_heap(heap, heap + size, worse);
      } else if (r2 > bound) {
        std::pop_heap(heap, heap + size, worse);
        heap[size - 1] = i;
        std::push_heap(heap, heap + size, worse);
      }
    }
    for (int i = 0; i < size; ++i) out[i] = order_[static_cast<std::size_t>(heap[i])];
    return size;
  }

 private:
  struct point {
    int x, y;
  };

  // Squared distance from p to the nearest inserted corner (at least one is inserted); when
  // `bound` >= 0, any value <= bound may be returned as soon as a corner that close is found.
  std::int64_t nearest(point p, int gw, int gh, std::int64_t bound) const noexcept {
    const int cx = p.x / cell, cy = p.y / cell;
    std::int64_t best = std::numeric_limits<std::int64_t>::max();
    const int rmax = std::max(std::max(cx, gw - 1 - cx), std::max(cy, gh - 1 - cy));
    const int* head = head_.data();
    const int* next = next_.data();
    const point* xy = xy_.data();
    // Returns true when a corner within `bound` was found (the search can stop).
    auto visit = [&](int gx, int gy) {
      for (int j = head[gy * gw + gx]; j >= 0; j = next[j]) {
        const std::int64_t dx = xy[j].x - p.x, dy = xy[j].y - p.y;
        const std::int64_t d2 = dx * dx + dy * dy;
        if (d2 < best) {
          best = d2;
          if (d2 <= bound) return true;
        }
      }
      return false;
    };
    for (int r = 0; r <= rmax; ++r) {
      const int y0 = cy - r, y1 = cy + r, x0 = std::max(0, cx - r), x1 = std::min(gw - 1, cx + r);
      if (y0 >= 0)
        for (int gx = x0; gx <= x1; ++gx)
          if (visit(gx, y0)) return best;
      if (r > 0 && y1 < gh)
        for (int gx = x0; gx <= x1; ++gx)
          if (visit(gx, y1)) return best;
      const int ya = std::max(0, y0 + 1), yb = std::min(gh - 1, y1 - 1);
      if (r > 0)
        for (int gy = ya; gy <= yb; ++gy) {
          if (cx - r >= 0 && visit(cx - r, gy)) return best;
          if (cx + r < gw && visit(cx + r, gy)) return best;
        }
      // Every corner in a farther ring is more than r cells away from p.
      const std::int64_t reach = static_cast<std::int64_t>(r) * cell;
      if (best <= reach * reach) break;
    }
    return best;
  }

  std::vector<int> order_;        ///< candidate indices by score, descending
  std::vector<std::int64_t> r2_;  ///< squared suppression radius per sorted position
  std::vector<int> next_;         ///< grid chains over sorted positions
  std::vector<int> pick_;         ///< the heap of the k best sorted positions
  std::vector<point> xy_;         ///< positions per sorted position
  std::vector<int> head_;         ///< first sorted position per grid cell
  int max_w_ = 0, max_h_ = 0;
};

}  // namespace quadnav::features::detail
