// voxray: the command-line front end (DESIGN.md §3). Thin by design: it parses
// arguments, loads the scene and volume through io, and calls a renderer.
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/render_params.h"
#include "core/transfer_function.h"
#include "cpu/cpu_renderer.h"
#include "gl/egl_context.h"
#include "gl/gl_renderer.h"
#include "io/load_volume.h"
#include "io/image_io.h"
#include "io/scene_file.h"
#include "viewer/viewer.h"

using namespace voxray;
using nlohmann::json;

namespace {

constexpr int kExitBadInput = 1;
constexpr int kExitUsage = 2;

json vec3Json(glm::dvec3 v) { return json::array({v.x, v.y, v.z}); }

int runInfo(const std::string& input, bool as_json) {
  std::optional<RawLayout> raw;
  std::filesystem::path path = input;
  if (isSceneFile(input)) {
    Scene scene = loadScene(input, {});
    path = scene.volume.path;
    raw = scene.volume.raw;
  }
  Volume v = loadVolume(path, raw);
  auto bounds = v.worldBounds();
  json direction = json::array();
  for (int row = 0; row < 3; ++row) direction.push_back(json::array({v.direction[0][row], v.direction[1][row], v.direction[2][row]}));
  json info = {{"path", path.string()},
               {"dims", {v.dims[0], v.dims[1], v.dims[2]}},
               {"type", scalarTypeName(v.type)},
               {"spacing", vec3Json(v.spacing)},
               {"origin", vec3Json(v.origin)},
               {"direction", direction},
               {"bounds", {vec3Json(bounds[0]), vec3Json(bounds[1])}},
               {"range", {v.range[0], v.range[1]}},
               {"bytes", v.byteCount()}};
  if (as_json) {
    std::cout << info.dump() << "\n";
    return 0;
  }
  std::cout << "file:      " << path.string() << "\n"
            << "dims:      " << v.dims[0] << " x " << v.dims[1] << " x " << v.dims[2] << "\n"
            << "type:      " << scalarTypeName(v.type) << "\n"
            << "spacing:   " << info["spacing"].dump() << " mm\n"
            << "origin:    " << info["origin"].dump() << "\n"
            << "direction: " << direction.dump() << "\n"
            << "bounds:    " << info["bounds"].dump() << "\n"
            << "range:     " << info["range"].dump() << "\n";
  return 0;
}

struct RenderOptions {
  std::string input, output, size, renderer = "cpu";
  std::vector<std::string> settings;
  int threads = 0;
  bool stats = false;
  int bit_depth = 0;  // 0: not given (8 for PNG)
  int turntable = 0;  // frames; 0: one plain render
};

// Bad usage found after parsing (exit code 2, like CLI11's own errors).
class UsageError : public Error {
 public:
  using Error::Error;
};

ImageFormat outputFormat(const RenderOptions& opt) {
  const std::filesystem::path out = opt.output;
  auto format = imageFormatFor(out, opt.bit_depth == 16 ? 16 : 8);
  if (!format)
    throw UsageError("-o " + opt.output + ": unknown output format '" + out.extension().string() +
                     "'; use .png (8-bit, or 16-bit with --bit-depth 16) or .exr (32-bit float)");
  if (*format == ImageFormat::exr && opt.bit_depth != 0)
    throw UsageError("--bit-depth applies to PNG output only; EXR is always 32-bit float");
  return *format;
}

// The frame files of a turntable: OUT as a printf pattern when it holds one conversion
// %d (flags and width allowed, e.g. turn_%03d.png), else OUT's stem + _0000 + extension.
std::vector<std::filesystem::path> turntableNames(const std::string& out, int frames) {
  const auto percent = out.find('%');
  std::vector<std::filesystem::path> names;
  char name[4096];
  for (int k = 0; k < frames; ++k) {
    if (percent == std::string::npos) {
      const std::filesystem::path path = out;
      std::snprintf(name, sizeof name, "_%04d", k);
      names.push_back(path.parent_path() / (path.stem().string() + name + path.extension().string()));
      continue;
    }
    const auto conversion = out.find_first_not_of("0123456789", percent + 1);
    if (conversion == std::string::npos || out[conversion] != 'd' || out.find('%', percent + 1) != std::string::npos)
      throw UsageError("-o " + out + ": a turntable pattern takes one %d conversion (e.g. turn_%03d.png)");
    std::snprintf(name, sizeof name, "%s%0*d%s", out.substr(0, percent).c_str(),
                  std::atoi(out.substr(percent + 1, conversion - percent - 1).c_str()), k,
                  out.substr(conversion + 1).c_str());
    names.push_back(name);
  }
  return names;
}

// "[#####.....] 12/36 frames, 1.2 s/frame", redrawn in place on a terminal.
void showProgress(int done, int frames, double seconds_per_frame) {
  constexpr int kWidth = 30;
  const int filled = done * kWidth / frames;
  std::fprintf(stderr, "\r[%s%s] %d/%d frames, %.2f s/frame", std::string(std::size_t(filled), '#').c_str(),
               std::string(std::size_t(kWidth - filled), '.').c_str(), done, frames, seconds_per_frame);
  if (done == frames) std::fputc('\n', stderr);
  std::fflush(stderr);
}

int runRender(const RenderOptions& opt) {
  const ImageFormat format = outputFormat(opt);
  const int frames = std::max(opt.turntable, 1);
  const std::vector<std::filesystem::path> outputs =
      opt.turntable > 0 ? turntableNames(opt.output, frames) : std::vector<std::filesystem::path>{opt.output};
  Scene scene = loadScene(opt.input, opt.settings);
  if (!opt.size.empty()) {
    int w = 0, h = 0;
    char tail = 0;
    if (std::sscanf(opt.size.c_str(), "%dx%d%c", &w, &h, &tail) != 2 || w < 1 || h < 1 || w > 16384 || h > 16384)
      throw Error("--size '" + opt.size + "': expected WxH with both from 1 to 16384, e.g. --size 512x512");
    scene.image.width = w;
    scene.image.height = h;
  }
  Volume volume = loadVolume(scene.volume.path, scene.volume.raw);
  resolveTransferFunction(scene.tf);
  TransferTable table = bakeTransferFunction(scene.tf, volume.range);
  const ResolvedCamera start = resolveCamera(scene, volume);
  // The GL context and renderer are made once and serve every frame.
  std::unique_ptr<EglContext> context;
  std::unique_ptr<GlRenderer> gl;
  const bool progress_bar = opt.turntable > 0 && ::isatty(STDERR_FILENO);
  const auto began = std::chrono::steady_clock::now();
  for (int frame = 0; frame < frames; ++frame) {
    if (opt.turntable > 0) setSceneCamera(scene, turntableCamera(start, frame, frames));
    RenderParams params = makeRenderParams(scene, volume);
    RenderStats stats;
    Image image;
    if (opt.renderer == "gl") {
      if (!gl) {
        context = EglContext::createHeadless();
        gl = std::make_unique<GlRenderer>();
        gl->setVolume(volume);
        gl->setTransferFunction(table, params);  // the camera does not enter it
      }
      GlStats gl_stats;
      image = gl->render(params, &gl_stats);
      stats.ms = gl_stats.ms;
      stats.samples = gl_stats.samples;
      stats.threads = 1;
    } else {
      image = renderCpu(volume, params, table, opt.threads, &stats);
    }
    writeImageAtomic(outputs[std::size_t(frame)], image, format);
    if (opt.stats) {
      json line = {{"ms", stats.ms},         {"samples", stats.samples},   {"width", image.width},
                   {"height", image.height}, {"renderer", opt.renderer},   {"threads", stats.threads},
                   {"mode", renderModeName(scene.render.mode)}, {"frames", scene.render.frames},
                   {"samples_per_second", stats.ms > 0 ? double(stats.samples) / (stats.ms * 1e-3) : 0.0}};
      if (opt.turntable > 0) line["turntable_frame"] = frame;
      std::cout << line.dump() << std::endl;
    }
    const double seconds_per_frame =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - began).count() / double(frame + 1);
    if (progress_bar) showProgress(frame + 1, frames, seconds_per_frame);
    else if (opt.turntable > 0 && frame + 1 == frames)
      std::fprintf(stderr, "voxray: turntable: %d frames written, %s ... %s, %.2f s/frame\n", frames,
                   outputs.front().c_str(), outputs.back().c_str(), seconds_per_frame);
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"voxray: ray-marching volume renderer"};
  app.require_subcommand(1);

  std::string info_input;
  bool info_json = false;
  CLI::App* info = app.add_subcommand("info", "Print a volume's size, type, geometry and value range");
  info->add_option("INPUT", info_input, "volume file or folder, or a scene .json")->required();
  info->add_flag("--json", info_json, "print one JSON object");

  RenderOptions render_options;
  CLI::App* render = app.add_subcommand("render", "Render a volume or scene to a PNG or EXR image");
  render->add_option("INPUT", render_options.input, "volume file or folder, or a scene .json")->required();
  render->add_option("-o,--output", render_options.output,
                     "output image: .png (8-bit, or 16-bit with --bit-depth 16) or .exr (32-bit float, premultiplied); "
                     "with --turntable a printf pattern such as turn_%03d.png")
      ->required();
  render->add_option("--bit-depth", render_options.bit_depth, "bits per PNG channel: 8 (default) or 16")
      ->check(CLI::IsMember({8, 16}));
  render->add_option("--turntable", render_options.turntable,
                     "render N frames orbiting the target about the camera's up axis, 360/N degrees apart")
      ->check(CLI::Range(1, 100000));
  render->add_option("--size", render_options.size, "image size WxH (overrides image.width/height)");
  render->add_option("--renderer", render_options.renderer, "cpu or gl")->check(CLI::IsMember({"cpu", "gl"}));
  render->add_option("--set", render_options.settings, "KEY=VALUE: set a scene key (JSON value or bare string)");
  render->add_option("--threads", render_options.threads, "worker threads (default: all)")->check(CLI::Range(1, 1024));
  render->add_flag("--stats", render_options.stats, "print render statistics as one JSON line");

  ViewerOptions viewer_options;
  CLI::App* view = app.add_subcommand("view", "Open the interactive viewer");
  view->add_option("INPUT", viewer_options.input, "volume file or folder, or a scene .json");
  view->add_option("--screenshot", viewer_options.screenshot, "save the rendered image to this PNG, then quit");
  view->add_option("--quit-after-frames", viewer_options.quit_after_frames, "frames to render before the screenshot")
      ->check(CLI::Range(1, 100000));
  view->add_option("--renderer", viewer_options.renderer,
                   "auto (the CPU on a software OpenGL such as llvmpipe, else the GPU), gl or cpu")
      ->check(CLI::IsMember({"auto", "gl", "cpu"}));

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp&) {
    std::cout << app.help();
    return 0;
  } catch (const CLI::ParseError& e) {
    if (e.get_exit_code() == 0) return app.exit(e);
    std::cerr << "voxray: error: " << e.what() << " (run 'voxray --help')\n";
    return kExitUsage;
  }

  try {
    if (*info) return runInfo(info_input, info_json);
    if (*render) return runRender(render_options);
    if (*view) return runViewer(viewer_options);
  } catch (const UsageError& e) {
    std::cerr << "voxray: error: " << e.what() << " (run 'voxray --help')\n";
    return kExitUsage;
  } catch (const Error& e) {
    std::cerr << "voxray: error: " << e.what() << "\n";
    return kExitBadInput;
  } catch (const std::bad_alloc&) {
    std::cerr << "voxray: error: out of memory\n";
    return kExitBadInput;
  } catch (const std::exception& e) {
    std::cerr << "voxray: error: " << e.what() << "\n";
    return kExitBadInput;
  }
  return kExitUsage;
}
