// At most N events in each one-second window: what a flood may make a service write (a
// refusal reply, a log line). Not thread-safe: one per thread that uses it.
#pragma once

#include <chrono>
#include <cstdint>

namespace modalab::services {

class PerSecondBudget {
 public:
  using Clock = std::chrono::steady_clock;
  explicit PerSecondBudget(uint64_t per_second) : per_second_(per_second) {}
  // Starts a new window when a second has passed since the last one began; returns how
  // many takes the ended window refused (0 within a window), so the caller can say so.
  uint64_t roll(Clock::time_point now) {
    if (now - window_ < std::chrono::seconds(1)) return 0;
    const uint64_t refused = refused_;
    window_ = now;
    taken_ = refused_ = 0;
    return refused;
  }
  // True while this window has budget left (and counts it); false counts a refusal.
  bool take() {
    if (taken_ < per_second_) return ++taken_, true;
    ++refused_;
    return false;
  }
  uint64_t per_second() const { return per_second_; }

 private:
  uint64_t per_second_;
  Clock::time_point window_{};
  uint64_t taken_ = 0, refused_ = 0;
};

}  // namespace modalab::services
