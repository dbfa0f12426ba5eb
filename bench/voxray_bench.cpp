// voxray_bench: times repeated renders of one scene in one process, so that start-up,
// volume upload and shader compilation (llvmpipe compiles at the first draw) are not
// counted. Prints one JSON line: per-frame times, median, samples per second, and the
// process's peak resident memory (volume, brick grid, GL copies and images included; with gl,
// as in `voxray render`, the host copy of the voxels is released once it is uploaded).
//   voxray_bench SCENE --renderer cpu|gl [--frames N] [--warmup N] [--size WxH] [--threads N] [--set K=V]...
//                [--without skipping|cell-mask|y-pairs]... [--simd-target NAME]
// --without and --simd-target switch one technique of the CPU renderer off, for the ablation
// (bench/ablation.py): the bricks' leaps and the cell mask (skipping), the cell mask alone,
// the y-pair copy, or the widest instruction set (NAME: one of simdTargetNames()).
#include <algorithm>
#include <chrono>
#include <fstream>
#include <iostream>
#include <optional>
#include <sstream>

#include <CLI/CLI.hpp>
#include <epoxy/gl.h>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/render_params.h"
#include "core/transfer_function.h"
#include "cpu/cpu_renderer.h"
#include "gl/egl_context.h"
#include "gl/gl_renderer.h"
#include "io/load_volume.h"
#include "io/png_io.h"
#include "io/scene_file.h"
#include "bench_common.h"

using namespace voxray;

namespace {

// Resident memory of this process from /proc/self/status, in MiB, read in one pass: VmHWM (the
// peak), VmRSS (now) and RssFile (the part of now mapped from files). Not getrusage's
// ru_maxrss: Linux carries that over from the parent across fork + exec, so under a Python
// driver it would report the driver's size.
struct Resident {
  double peak = 0.0, now = 0.0, file = 0.0;
};
Resident readResident() {
  Resident r;
  std::ifstream status("/proc/self/status");
  for (std::string line; std::getline(status, line);) {
    const auto colon = line.find(':');
    if (colon == std::string::npos) continue;
    const std::string field = line.substr(0, colon);
    double* into = field == "VmHWM" ? &r.peak : field == "VmRSS" ? &r.now : field == "RssFile" ? &r.file : nullptr;
    if (!into) continue;
    std::istringstream value(line.substr(colon + 1));
    double kib = 0.0;
    value >> kib;
    *into = kib / 1024.0;
  }
  return r;
}

// The private part of the peak: resident pages less those mapped from files (the libraries'
// code and read-only data: llvmpipe's LLVM alone is most of a GL row's), which are shared with
// every process that maps them and which the kernel can drop and read again. Exact only while
// the peak is resident, so it is read at the points where a peak can fall (after the upload,
// before a gl run releases the host copy of the voxels; after each frame) and kept where the
// peak then was the process's peak so far; reported only if no later peak passed it.
struct PeakPrivate {
  double mib = -1.0, at_peak_mib = -1.0;  // the reading, and VmHWM when it was taken
  void read() {
    const Resident r = readResident();
    if (r.peak - r.now < 0.5) mib = r.peak - r.file, at_peak_mib = r.peak;
  }
  bool known() const { return mib >= 0.0 && readResident().peak - at_peak_mib < 0.5; }
};

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"voxray_bench"};
  std::string scene_path, renderer = "cpu", size, output;
  std::vector<std::string> settings, without;
  std::string simd_target;
  int frames = 7, warmup = 1, threads = 0;
  app.add_option("SCENE", scene_path)->required();
  app.add_option("--renderer", renderer)->check(CLI::IsMember({"cpu", "gl"}));
  app.add_option("--frames", frames)->check(CLI::Range(1, 1000));
  app.add_option("--warmup", warmup)->check(CLI::Range(0, 100));
  app.add_option("--size", size);
  app.add_option("--threads", threads);
  app.add_option("--set", settings);
  app.add_option("-o,--output", output, "PNG of the last frame");
  app.add_option("--without", without)->check(CLI::IsMember({"skipping", "cell-mask", "y-pairs"}));
  app.add_option("--simd-target", simd_target);
  CLI11_PARSE(app, argc, argv);
  try {
    bench::appendSizeSettings(size, settings);
    Scene scene = loadScene(scene_path, settings);
    Volume volume = loadVolume(scene.volume);
    resolveTransferFunction(scene.tf);
    TransferTable table = bakeTransferFunction(scene.tf, volume.range);
    RenderParams params = makeRenderParams(scene, volume);
    auto off = [&](const char* technique) { return std::find(without.begin(), without.end(), technique) != without.end(); };
    if (off("skipping")) params.mode.w = 0;
    const std::vector<std::string> simd_targets = simdTargetNames();  // before any is forced
    if (!simd_target.empty() && !forceSimdTarget(simd_target)) {
      std::string known;
      for (const std::string& name : simd_targets) known += " " + name;
      throw Error("--simd-target " + simd_target + ": not one of this build and processor's:" + known);
    }

    PeakPrivate peak_private;
    std::unique_ptr<EglContext> context;
    std::unique_ptr<GlRenderer> gl;
    std::string gl_renderer;  // which OpenGL ran it (llvmpipe, or a GPU driver), for the report
    double gl_context_mib = 0.0;  // what the context and the compiled shaders hold before any volume
    if (renderer == "gl") {
      const double before = readResident().now;
      context = EglContext::createHeadless();
      gl_renderer = std::string(reinterpret_cast<const char*>(glGetString(GL_RENDERER))) + ", " +
                    reinterpret_cast<const char*>(glGetString(GL_VERSION));
      gl = std::make_unique<GlRenderer>();
      gl_context_mib = readResident().now - before;
      gl->setVolume(volume);
      gl->setTransferFunction(table, params);
      peak_private.read();
      volume.data = VoxelStorage();  // as `voxray render` does: the texture holds the voxels
    }
    // One CPU renderer for the run, prepared as the viewer's: what it builds once per volume
    // (the y-pair copy here, the brick grid in the warm-up frame) is not timed; every frame
    // still sets the TF, with its occupancy map.
    std::optional<CpuRenderer> cpu;
    if (!gl) {
      cpu.emplace(volume);
      if (!off("y-pairs")) cpu->prepareForManyFrames(threads);
      cpu->useCellMask(!off("cell-mask"));
    }
    std::vector<double> ms;
    std::uint64_t samples = 0;
    int used_threads = 1;
    Image last;
    for (int i = 0; i < warmup + frames; ++i) {
      // The previous frame goes first, so that the peak is one picture's, as in `voxray render`
      // (holding it across the next render added a whole float image: 16 MiB at 1024²).
      last = Image();
      auto start = std::chrono::steady_clock::now();
      if (gl) {
        GlStats stats;
        last = gl->render(params, &stats);
        samples = stats.samples;
      } else {
        RenderStats stats;
        last = renderCpu(*cpu, params, table, threads, &stats);
        samples = stats.samples;
        used_threads = stats.threads;
      }
      double t = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
      if (i >= warmup) ms.push_back(t);
      peak_private.read();
    }
    // The peak of loading, preparing and rendering, read before the PNG for the PSNR is written:
    // stb's encoder holds the filtered rows and the whole compressed file (~10 MiB at 1024²), a
    // cost of this harness, not of rendering.
    const double peak_rss_mib = readResident().peak;
    const bool peak_private_known = peak_private.known();
    if (!output.empty()) writePngAtomic(output, last.width, last.height, toRgba8(last));
    std::vector<double> sorted = ms;
    std::sort(sorted.begin(), sorted.end());
    double median = sorted.size() % 2 ? sorted[sorted.size() / 2]
                                      : 0.5 * (sorted[sorted.size() / 2 - 1] + sorted[sorted.size() / 2]);
    nlohmann::json out = {{"renderer", renderer},           {"scene", scene_path},
                          {"width", params.image.x},        {"height", params.image.y},
                          {"frames", frames},               {"ms", ms},
                          {"median_ms", median},            {"samples", samples},
                          {"threads", used_threads},
                          {"samples_per_second", double(samples) / (median * 1e-3)}};
    out["max_rss_mib"] = peak_rss_mib;
    if (peak_private_known) out["peak_private_mib"] = peak_private.mib;
    out["gl_context_mib"] = gl_context_mib;
    out["gl_renderer"] = gl_renderer;
    out["simd_target"] = simdTargetName();
    out["simd_targets"] = simd_targets;
    out["without"] = without;
    std::cout << out.dump() << "\n";
  } catch (const Error& e) {
    std::cerr << "voxray_bench: error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
