#pragma once
// tbb::parallel_for in an arena, with the hand-over of work made visible to ThreadSanitizer.
//
// Debian's libtbb is not instrumented: the atomics through which it passes a task to a worker
// and reports it done are invisible to TSan, so every read a worker makes of data the calling
// thread wrote before the loop (the render parameters, the volume, the image) would look like a
// race. Under TSan (scripts/sanitize thread) two happens-before edges are added by hand, each
// on its own address: `start`, released by the caller before the loop and acquired at the
// start of every body; `done`, released at the end of every body and acquired by the caller
// after the loop. No body acquires what another body released, so a race between two tiles is
// still reported. Outside a TSan build the annotations compile to nothing.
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
#include <sanitizer/tsan_interface.h>
#endif

namespace voxray {

namespace tsan {
#if defined(VOXRAY_TSAN)
inline void release(void* edge) { __tsan_release(edge); }
inline void acquire(void* edge) { __tsan_acquire(edge); }
#else
inline void release(void*) {}
inline void acquire(void*) {}
#endif
}  // namespace tsan

// Runs body(subrange) over range on arena's threads (the caller's included) and returns when
// every subrange is done.
template <typename Range, typename Body>
void parallelFor(tbb::task_arena& arena, const Range& range, const Body& body) {
  char start = 0, done = 0;  // only their addresses are used: one edge each
  tsan::release(&start);
  arena.execute([&] {
    tbb::parallel_for(range, [&](const Range& subrange) {
      tsan::acquire(&start);
      body(subrange);
      tsan::release(&done);
    });
  });
  tsan::acquire(&done);
}

}  // namespace voxray
