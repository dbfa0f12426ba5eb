#pragma once
// The CPU renderer's parallel loop: tbb::parallel_for in an arena, or, in a ThreadSanitizer
// build, the same pieces of work on plain std::threads.
//
// Why the second: Debian's libtbb is not instrumented. The atomics through which it hands a task
// to a worker, and reports it done, are invisible to TSan, so the task records, the copied loop
// body and the caller's stack (reused once the loop returns) all look raced on: ~490 reports per
// run of voxray_threaded_tests with GCC, 216 with clang even with happens-before annotations
// (__tsan_release / __tsan_acquire) around every body, because the records are read before a
// body starts and written after it ends. What TSan is for here is voxray's tile bodies: whether
// two of them, or a body and the caller, touch the same memory without order. So under TSan the
// range is split as parallel_for splits it (down to the grain size) and the pieces are dealt out
// round robin to max_concurrency() threads, the caller being one of them; creating and joining
// the threads is the only synchronisation, and every piece runs beside the others. TBB's
// scheduler itself is left to TBB's own tests. A body must not throw (the renderer's do not).
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#if defined(__SANITIZE_THREAD__)
#define VOXRAY_TSAN 1
#elif defined(__has_feature)
#if __has_feature(thread_sanitizer)
#define VOXRAY_TSAN 1
#endif
#endif

#if defined(VOXRAY_TSAN)
#include <cstddef>
#include <thread>
#include <vector>
#endif

namespace voxray {

// The worker count a caller's `threads` asks for: itself when positive, else every hardware
// thread. The renderer's frames and the builders it calls (cell mask, y-pair copy) all count so.
inline int workerCount(int threads) { return threads > 0 ? threads : tbb::this_task_arena::max_concurrency(); }

// Runs body(piece) over pieces covering range on arena's threads (the caller's included) and
// returns when every piece is done.
template <typename Range, typename Body>
void parallelFor(tbb::task_arena& arena, const Range& range, const Body& body) {
#if defined(VOXRAY_TSAN)
  std::vector<Range> pieces{range};
  for (std::size_t i = 0; i < pieces.size();) {
    if (!pieces[i].is_divisible()) {
      ++i;
      continue;
    }
    Range first = pieces[i];
    Range second(first, tbb::split());  // first keeps one half, second takes the other
    pieces[i] = first;
    pieces.push_back(second);
  }
  const std::size_t threads = std::size_t(arena.max_concurrency() > 1 ? arena.max_concurrency() : 1);
  auto run = [&](std::size_t thread) {
    for (std::size_t i = thread; i < pieces.size(); i += threads) body(pieces[i]);
  };
  std::vector<std::thread> workers;
  for (std::size_t t = 1; t < threads; ++t) workers.emplace_back(run, t);
  run(0);
  for (std::thread& worker : workers) worker.join();
#else
  arena.execute([&] { tbb::parallel_for(range, body); });
#endif
}

}  // namespace voxray
