/// @file
/// ORB-SLAM's quadtree distribution of keypoints (Mur-Artal and Tardos, ORB-SLAM2, 2017): the
/// level's box is cut into about-square root nodes, nodes with more than one keypoint are split
/// in four until there are at least N nodes (largest nodes first in the last round), and each
/// node keeps one keypoint. Own implementation on flat arrays: no allocation after reserve().
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

namespace quadnav::features::detail {

/// A FAST corner on a level: integer position and score (plus a secondary rank, see orb.hpp).
struct candidate {
  std::int32_t x, y;
  std::int32_t score;
  std::int32_t rank;  ///< the retention key inside a node (larger wins)
};

class quadtree {
 public:
  struct node {
    int ux, uy, bx, by;  ///< [ux, bx) x [uy, by) in box coordinates (ORB-SLAM's integer bounds)
    int begin, end;      ///< range of keys_
  };

  /// Reserves for up to `max_candidates` keypoints and `max_nodes` nodes. Allocates.
  void reserve(std::size_t max_candidates, std::size_t max_nodes) {
    if (keys_.size() < max_candidates) {
      keys_.assign(max_candidates, 0);
      tmp_.assign(max_candidates, 0);
    }
    if (nodes_.capacity() < max_nodes + 8) nodes_.reserve(max_nodes + 8);
    if (order_.capacity() < max_nodes + 8) order_.reserve(max_nodes + 8);
  }

  /// A key holds the candidate's box position (x in bits 48-63, y in 32-47) and its index
  /// (bits 0-31), so that splitting reads no candidate memory.
  static std::uint64_t make_key(int x, int y, int index) noexcept {
    return static_cast<std::uint64_t>(static_cast<std::uint16_t>(x)) << 48 |
           static_cast<std::uint64_t>(static_cast<std::uint16_t>(y)) << 32 |
           static_cast<std::uint32_t>(index);
  }
  static int key_x(std::uint64_t k) noexcept { return static_cast<int>(k >> 48); }
  static int key_y(std::uint64_t k) noexcept { return static_cast<int>((k >> 32) & 0xFFFFu); }
  static int key_index(std::uint64_t k) noexcept { return static_cast<int>(k & 0xFFFFFFFFu); }
  std::size_t node_capacity() const noexcept { return nodes_.capacity() - 8; }

  /// Distributes `n` candidates of the box [minx, maxx) x [miny, maxy) (level coordinates) into
  /// at least `target` nodes when there are that many, and writes the index of the retained
  /// candidate of each node to `keep` (capacity node_capacity()). Returns the count. The kept
  /// keypoint of a node is the one with the largest `rank`; ties go to the earliest candidate.
  /// Requires the candidates inside the box, a box under 16384 pixels on a side and fewer than
  /// 2^20 nodes (the packed sort keys).
  int distribute(const candidate* c, int n, int minx, int maxx, int miny, int maxy, int target,
                 int* keep) noexcept {
    nodes_.clear();
    if (n <= 0 || target <= 0) return 0;
    const int bw = maxx - minx, bh = maxy - miny;
    int nini = static_cast<int>(std::lround(static_cast<float>(bw) / static_cast<float>(bh)));
    nini = std::max(1, nini);
    const float hx = static_cast<float>(bw) / static_cast<float>(nini);
    const std::size_t cap = node_capacity();
    // Root nodes; keys placed by counting sort on the root index.
    int counts[64] = {};
    if (nini > 64) nini = 64;
    auto root_of = [&](int i) {
      const int r = static_cast<int>(static_cast<float>(c[i].x - minx) / hx);
      return std::min(std::max(r, 0), nini - 1);
    };
    for (int i = 0; i < n; ++i) ++counts[root_of(i)];
    int starts[65];
    starts[0] = 0;
    for (int r = 0; r < nini; ++r) starts[r + 1] = starts[r] + counts[r];
    int fill[64];
    for (int r = 0; r < nini; ++r) fill[r] = starts[r];
    for (int i = 0; i < n; ++i)
      keys_[static_cast<std::size_t>(fill[root_of(i)]++)] =
          make_key(c[i].x - minx, c[i].y - miny, i);
    for (int r = 0; r < nini; ++r) {
      if (counts[r] == 0) continue;
      node nd{static_cast<int>(hx * static_cast<float>(r)),
              0,
              static_cast<int>(hx * static_cast<float>(r + 1)),
              bh,
              starts[r],
              starts[r + 1]};
      if (nodes_.size() < cap) nodes_.push_back(nd);
    }
    const int guard_max = 64 * target + 1024;
    int guard = 0;
    while (static_cast<int>(nodes_.size()) < target && guard++ < guard_max) {
      int expandable = 0;
      for (const node& nd : nodes_) expandable += (nd.end - nd.begin > 1) ? 1 : 0;
      if (expandable == 0) break;
      if (static_cast<int>(nodes_.size()) + 3 * expandable > target) {
        // Last rounds: split the most populated nodes first until the target is reached. Ties
        // are broken by position, so the result does not depend on the sort implementation.
        while (static_cast<int>(nodes_.size()) < target && guard++ < guard_max) {
          // Sort keys: (more keys first, then uy, then ux), unique since nodes are disjoint;
          // the node index rides in the low 20 bits.
          order_.clear();
          for (std::size_t i = 0; i < nodes_.size(); ++i) {
            const node& nd = nodes_[i];
            const int size = nd.end - nd.begin;
            if (size > 1)
              order_.push_back(
                  (static_cast<std::uint64_t>(0xFFFFFu - static_cast<unsigned>(size)) << 44) |
                  (static_cast<std::uint64_t>(static_cast<unsigned>(nd.uy) & 0x3FFFu) << 34) |
                  (static_cast<std::uint64_t>(static_cast<unsigned>(nd.ux) & 0x3FFFu) << 20) |
                  static_cast<std::uint64_t>(i));
          }
          if (order_.empty()) break;
          std::sort(order_.begin(), order_.end());
          bool full = false;
          for (std::uint64_t o : order_) {
            const std::size_t idx = static_cast<std::size_t>(o & 0xFFFFFu);
            if (!split(idx, cap)) {
              full = true;
              break;
            }
            if (static_cast<int>(nodes_.size()) >= target) break;
          }
          if (full) break;
        }
        break;
      }
      const std::size_t count = nodes_.size();
      for (std::size_t i = 0; i < count; ++i)
        if (nodes_[i].end - nodes_[i].begin > 1) split(i, cap);
    }
    int kept = 0;
    for (const node& nd : nodes_) {
      int best = key_index(keys_[static_cast<std::size_t>(nd.begin)]);
      for (int k = nd.begin + 1; k < nd.end; ++k) {
        const int i = key_index(keys_[static_cast<std::size_t>(k)]);
        if (c[i].rank > c[best].rank || (c[i].rank == c[best].rank && i < best)) best = i;
      }
      keep[kept++] = best;
    }
    return kept;
  }

 private:
  // Splits node i in four (ORB-SLAM's ceil halves); the first non-empty child replaces it, the
  // others are appended. Returns false when the node pool is full.
  bool split(std::size_t i, std::size_t cap) noexcept {
    // A split that leaves all keys in one child is repeated on that child (up to 32 times), so
    // each call separates keys when it can; this saves whole rounds of re-sorting.
    for (int repeat = 0; repeat < 32; ++repeat) {
      const std::size_t before = nodes_.size();
      if (!split_once(i, cap)) return false;
      if (nodes_.size() != before || nodes_[i].end - nodes_[i].begin <= 1) break;
    }
    return true;
  }

  bool split_once(std::size_t i, std::size_t cap) noexcept {
    const node nd = nodes_[i];
    const int hx = std::max(1, (nd.bx - nd.ux + 1) / 2);  // ceil((bx - ux) / 2)
    const int hy = std::max(1, (nd.by - nd.uy + 1) / 2);
    const int mx = nd.ux + hx, my = nd.uy + hy;
    int cnt[4] = {0, 0, 0, 0};
    auto child_of = [mx, my](std::uint64_t k) {
      return (key_x(k) < mx ? 0 : 1) + (key_y(k) < my ? 0 : 2);
    };
    for (int k = nd.begin; k < nd.end; ++k) ++cnt[child_of(keys_[static_cast<std::size_t>(k)])];
    int nonempty = 0;
    for (int q = 0; q < 4; ++q) nonempty += cnt[q] > 0 ? 1 : 0;
    if (nodes_.size() + static_cast<std::size_t>(nonempty - 1) > cap) return false;
    int start[4];
    start[0] = nd.begin;
    for (int q = 1; q < 4; ++q) start[q] = start[q - 1] + cnt[q - 1];
    int pos[4] = {start[0], start[1], start[2], start[3]};
    for (int k = nd.begin; k < nd.end; ++k) {
      const std::uint64_t key = keys_[static_cast<std::size_t>(k)];
      tmp_[static_cast<std::size_t>(pos[child_of(key)]++)] = key;
    }
    std::copy(tmp_.begin() + nd.begin, tmp_.begin() + nd.end, keys_.begin() + nd.begin);
    const node child[4] = {{nd.ux, nd.uy, mx, my, start[0], start[0] + cnt[0]},
                           {mx, nd.uy, nd.bx, my, start[1], start[1] + cnt[1]},
                           {nd.ux, my, mx, nd.by, start[2], start[2] + cnt[2]},
                           {mx, my, nd.bx, nd.by, start[3], start[3] + cnt[3]}};
    bool replaced = false;
    for (int q = 0; q < 4; ++q) {
      if (cnt[q] == 0) continue;
      if (!replaced) {
        nodes_[i] = child[q];
        replaced = true;
      } else {
        nodes_.push_back(child[q]);
      }
    }
    return true;
  }

  std::vector<std::uint64_t> keys_, tmp_;
  std::vector<node> nodes_;
  std::vector<std::uint64_t> order_;
};

}  // namespace quadnav::features::detail
