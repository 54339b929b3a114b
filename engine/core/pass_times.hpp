// Time spent in each pass of the graph, added up per thread: one counter per pass shared by
// the threads bounced its cache line between the cores once per batch, which cost 1.6% of the
// 97k dam break's step (perf: the stalled `lock add` after each batch).
#pragma once

#include <oneapi/tbb/task_arena.h>

#include <atomic>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <vector>

namespace usph::engine {

class PassTimes {
 public:
  // Counters for `passes` passes, a row for each thread of the current arena; all zero.
  void reset(std::size_t passes) {
    passes_ = passes;
    rows_ = static_cast<std::size_t>(tbb::this_task_arena::max_concurrency()) + 1;
    counters_ = std::vector<Counter>(rows_ * passes_);
  }
  // From any thread; the last row takes the threads outside the arena's numbering. Relaxed
  // atomics: a row is one thread's in the common case, and any sharing stays correct.
  void add(std::size_t pass, int64_t nanoseconds) {
    const int thread = tbb::this_task_arena::current_thread_index();
    const std::size_t row = thread >= 0 && static_cast<std::size_t>(thread) + 1 < rows_ ? thread : rows_ - 1;
    counters_[row * passes_ + pass].value.fetch_add(nanoseconds, std::memory_order_relaxed);
  }
  void add_since(std::size_t pass, std::chrono::steady_clock::time_point start) {
    add(pass, std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now() - start).count());
  }
  int64_t total(std::size_t pass) const {
    int64_t sum = 0;
    for (std::size_t row = 0; row < rows_; ++row) sum += counters_[row * passes_ + pass].value.load(std::memory_order_relaxed);
    return sum;
  }
  std::size_t size() const { return passes_; }
  void clear() {
    for (auto& counter : counters_) counter.value.store(0, std::memory_order_relaxed);
  }

 private:
  struct alignas(64) Counter {  // a cache line each: no two threads' counters share one
    std::atomic<int64_t> value{0};
  };
  std::size_t passes_ = 0, rows_ = 1;
  std::vector<Counter> counters_;
};

}  // namespace usph::engine
