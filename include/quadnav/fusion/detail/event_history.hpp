/// @file
/// The fixed-capacity event history of `fusion::eskf`: a ring of `Capacity` time-ordered events
/// (each with the filter state after it) plus one spare slot, so that a new event is built in
/// place and becomes part of the history only when `commit_append` says so (a failed step never
/// overwrites the oldest event). No allocation.
#pragma once

#include <cstddef>
#include <cstdint>

namespace quadnav::fusion::detail {

/// @tparam Event any type with a `std::int64_t t_ns` member (the events' times never decrease
/// along the logical indices 0 .. size() - 1).
template <class Event, std::size_t Capacity>
class event_history {
  static_assert(Capacity >= 1, "event_history: capacity 0");

 public:
  static constexpr std::size_t slots = Capacity + 1;  ///< Capacity events and the spare slot

  std::size_t size() const noexcept { return count_; }
  static constexpr std::size_t capacity() noexcept { return Capacity; }

  /// The event at logical index i (0 = oldest); i == size() is the spare slot.
  Event& at(std::size_t i) noexcept { return ring_[(head_ + i) % slots]; }
  const Event& at(std::size_t i) const noexcept { return ring_[(head_ + i) % slots]; }
  /// The newest event (size() > 0).
  Event& last() noexcept { return at(count_ - 1); }
  const Event& last() const noexcept { return at(count_ - 1); }
  /// The spare slot, where the next event is built.
  Event& spare() noexcept { return at(count_); }

  /// Empties the history (the slots keep their contents).
  void clear() noexcept {
    head_ = 0;
    count_ = 0;
  }

  /// Drops every event but the newest (size() > 0): what follows starts from it, and nothing
  /// older can be inserted before it.
  void keep_newest() noexcept {
    head_ = (head_ + count_ - 1) % slots;
    count_ = 1;
  }

  /// Makes the event in the spare slot part of the history, dropping the oldest event when the
  /// history is full.
  void commit_append() noexcept {
    if (count_ == Capacity)
      head_ = (head_ + 1) % slots;
    else
      ++count_;
  }

  /// Where an event at `t_ns` goes: the logical index after every event with time <= t_ns
  /// (size() for the newest; 0 when it is older than every event).
  std::size_t insertion_point(std::int64_t t_ns) const noexcept {
    std::size_t pos = count_;
    while (pos > 0 && at(pos - 1).t_ns > t_ns) --pos;
    return pos;
  }

  /// The last event with time <= t_ns (binary search). Precondition: at(0).t_ns <= t_ns.
  std::size_t last_at_or_before(std::int64_t t_ns) const noexcept {
    std::size_t lo = 0, hi = count_;  // invariant: at(lo).t_ns <= t_ns, answer in [lo, hi)
    while (hi - lo > 1) {
      const std::size_t mid = lo + (hi - lo) / 2;
      if (at(mid).t_ns <= t_ns)
        lo = mid;
      else
        hi = mid;
    }
    return lo;
  }

  /// Moves the events pos .. size() - 1 up by one (the newest into the spare slot), so that
  /// slot pos can take a late event. Undone by `close_gap(pos)`.
  void open_gap(std::size_t pos) noexcept {
    for (std::size_t i = count_; i > pos; --i) at(i) = at(i - 1);
  }
  /// Moves the events pos + 1 .. size() down by one, over slot pos.
  void close_gap(std::size_t pos) noexcept {
    for (std::size_t i = pos; i < count_; ++i) at(i) = at(i + 1);
  }

 private:
  Event ring_[slots];
  std::size_t head_ = 0, count_ = 0;
};

}  // namespace quadnav::fusion::detail
