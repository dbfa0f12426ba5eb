// bare_loop: the speed limit for the CPU ray marcher on one scene. It walks the same
// primary rays as renderCpu (voxray::primaryRay), over the same 16x16 tiles with
// oneTBB, and takes only trilinear samples at t0 + (k + 0.5)·Δ below t1: no transfer
// function, compositing, shading, jitter, early exit or empty-space skipping. What the
// full renderer reaches in samples per second, as a fraction of this loop, is the share
// of the memory + interpolation limit that the rest of the renderer leaves.
// Two loops are timed: one sample at a time with VoxelSampler (cpu/sampler.h), and runs
// of samples with the vectorised sampleRun (cpu/simd_sampler.h) that the renderer uses
// where it can, so the limit is known for both ways of sampling.
// Prints one JSON line, like voxray_bench.
//   bare_loop SCENE [--frames N] [--warmup N] [--size WxH] [--threads N] [--set K=V]...
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <iostream>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>
#include <tbb/blocked_range2d.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include "core/error.h"
#include "core/render_params.h"
#include "cpu/cpu_renderer.h"
#include "cpu/parallel.h"
#include "cpu/sampler.h"
#include "cpu/simd_sampler.h"
#include "io/load_volume.h"
#include "io/scene_file.h"
#include "bench_common.h"

using namespace voxray;

namespace {

// The tile size of renderCpu (cpu_renderer.cpp keeps its own copy private): same tiles,
// same load balance and cache behaviour per task.
constexpr int kTileSize = 16;

struct FrameResult {
  std::uint64_t samples = 0;
  double checksum = 0.0;  // sum of all samples: keeps the compiler from dropping the loads
};

// Walks every pixel's ray over the renderer's tiles; `sample_ray(origin, direction,
// t0, n)` takes the ray's n samples (index space, t in world units) and returns their sum.
template <typename SampleRay>
FrameResult marchAll(const RenderParams& params, tbb::task_arena& arena, const SampleRay& sample_ray) {
  const glm::mat4 index_from_world = params.indexFromWorld;
  const float step = params.dims.w;
  std::atomic<std::uint64_t> total_samples{0};
  std::atomic<double> total_sum{0.0};  // one atomic add per tile: free next to the tile's work
  arena.execute([&] {
    tbb::parallel_for(
        tbb::blocked_range2d<int>(0, params.image.y, kTileSize, 0, params.image.x, kTileSize),
        [&](const tbb::blocked_range2d<int>& tile) {
          std::uint64_t samples = 0;
          float sum = 0.0f;
          for (int y = tile.rows().begin(); y < tile.rows().end(); ++y)
            for (int x = tile.cols().begin(); x < tile.cols().end(); ++x) {
              RayInterval ray = primaryRay(params, x, y);
              if (!(ray.t0 < ray.t1)) continue;
              // The same index-space ray as the marcher: origin and direction mapped once,
              // the parameter t still in world units.
              glm::vec3 origin(index_from_world * glm::vec4(ray.origin, 1.0f));
              glm::vec3 direction = glm::mat3(index_from_world) * ray.direction;
              float count = std::ceil((ray.t1 - ray.t0) / step - 0.5f);
              int n = count > 0.0f ? int(std::min(count, 1e8f)) : 0;
              sum += sample_ray(origin, direction, ray.t0, n);
              samples += std::uint64_t(n);
            }
          total_samples += samples;
          total_sum.fetch_add(double(sum));
        });
  });
  return {total_samples.load(), total_sum.load()};
}

struct Timing {
  double median_ms = 0.0;
  std::vector<double> ms;
  FrameResult last;
};

template <typename Frame>
Timing timeFrames(int warmup, int frames, const Frame& frame) {
  Timing timing;
  for (int i = 0; i < warmup + frames; ++i) {
    auto start = std::chrono::steady_clock::now();
    timing.last = frame();
    double t = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
    if (i >= warmup) timing.ms.push_back(t);
  }
  std::vector<double> sorted = timing.ms;
  std::sort(sorted.begin(), sorted.end());
  timing.median_ms = sorted.size() % 2 ? sorted[sorted.size() / 2]
                                       : 0.5 * (sorted[sorted.size() / 2 - 1] + sorted[sorted.size() / 2]);
  return timing;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"bare_loop"};
  std::string scene_path, size;
  std::vector<std::string> settings;
  int frames = 7, warmup = 1, threads = 0;
  app.add_option("SCENE", scene_path)->required();
  app.add_option("--frames", frames)->check(CLI::Range(1, 1000));
  app.add_option("--warmup", warmup)->check(CLI::Range(0, 100));
  app.add_option("--size", size);
  app.add_option("--threads", threads, "0: every hardware thread");
  app.add_option("--set", settings);
  CLI11_PARSE(app, argc, argv);
  try {
    bench::appendSizeSettings(size, settings);
    Scene scene = loadScene(scene_path, settings);
    Volume volume = loadVolume(scene.volume);
    RenderParams params = makeRenderParams(scene, volume);
    const int thread_count = workerCount(threads);
    tbb::task_arena arena(thread_count);

    const float step = params.dims.w;

    Timing scalar = timeFrames(warmup, frames, [&] {
      return visitScalarType(volume.type, [&](auto tag) {
        const VoxelSampler<decltype(tag)> sampler(volume);
        return marchAll(params, arena, [&](glm::vec3 origin, glm::vec3 direction, float t0, int n) {
          float ray_sum = 0.0f;
          for (int k = 0; k < n; ++k) ray_sum += sampler.trilinear(origin + (t0 + (float(k) + 0.5f) * step) * direction);
          return ray_sum;
        });
      });
    });
    nlohmann::json out = {{"renderer", "bare_loop"},
                          {"scene", scene_path},
                          {"width", params.image.x},
                          {"height", params.image.y},
                          {"frames", frames},
                          {"ms", scalar.ms},
                          {"median_ms", scalar.median_ms},
                          {"samples", scalar.last.samples},
                          {"threads", thread_count},
                          {"checksum", scalar.last.checksum},
                          {"samples_per_second", double(scalar.last.samples) / (scalar.median_ms * 1e-3)}};

    if (simdSupports(volume)) {
      // With the y-pair copy of an 8-bit volume, as the renderer samples it (not timed).
      const YPairCopy y_pairs = yPairs(volume, thread_count);
      const SimdVolume simd_volume = makeSimdVolume(volume, &y_pairs);
      Timing simd = timeFrames(warmup, frames, [&] {
        return marchAll(params, arena, [&](glm::vec3 origin, glm::vec3 direction, float t0, int n) {
          const float o[3] = {origin.x, origin.y, origin.z}, d[3] = {direction.x, direction.y, direction.z};
          float run[kSimdRunMax];
          float ray_sum = 0.0f;
          for (int first = 0; first < n; first += kSimdRunMax) {
            int count = std::min(kSimdRunMax, n - first);
            sampleRun(simd_volume, o, d, t0, 0.5f, step, first, count, run);
            for (int i = 0; i < count; ++i) ray_sum += run[i];
          }
          return ray_sum;
        });
      });
      out["simd_target"] = simdTargetName();
      out["simd_median_ms"] = simd.median_ms;
      out["simd_checksum"] = simd.last.checksum;
      out["simd_samples_per_second"] = double(simd.last.samples) / (simd.median_ms * 1e-3);
    }
    std::cout << out.dump() << "\n";
  } catch (const Error& e) {
    std::cerr << "bare_loop: error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
