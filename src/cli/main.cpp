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
#include "core/memory_budget.h"
#include "core/render_params.h"
#include "io/load_volume.h"
#include "io/image_io.h"
#include "io/scene_file.h"
#include "render/scene_renderer.h"
#include "viewer/viewer.h"

using namespace voxray;
using nlohmann::json;

namespace {

constexpr int kExitBadInput = 1;
constexpr int kExitUsage = 2;

json vec3Json(glm::dvec3 v) { return json::array({v.x, v.y, v.z}); }

// Resolves the scene's TF; what its file holds that voxray cannot use goes to stderr.
void printWarnings(const std::vector<std::string>& warnings) {
  for (const auto& w : warnings) std::cerr << "voxray: warning: " << w << "\n";
}

void resolveWithWarnings(TransferFunctionDesc& tf) {
  std::vector<std::string> warnings;
  resolveTransferFunction(tf, &warnings);
  printWarnings(warnings);
}

// --max-memory SIZE sets the memory budget (core/memory_budget.h) before anything loads.
void applyMaxMemory(const std::string& text) {
  if (text.empty()) return;
  const auto bytes = parseByteSize(text);
  if (!bytes)
    throw Error("--max-memory '" + text +
                "': expected a size in bytes, or with K, M, G or T (powers of 1024), e.g. 512M or 2G");
  setMemoryBudget(*bytes);
}

constexpr const char* kMaxMemoryHelp =
    "memory budget for a volume and for a picture: bytes, or with K/M/G/T, e.g. 512M, 2G "
    "(default: half the physical memory)";

int runPresets(bool as_json) {
  json list = json::array();
  std::size_t width = 0;
  std::vector<std::string> skipped;
  std::vector<PresetInfo> presets = listPresets(&skipped);
  printWarnings(skipped);
  for (const auto& p : presets) {
    list.push_back({{"name", p.name}, {"description", p.description}, {"file", p.file.string()}});
    width = std::max(width, p.name.size());
  }
  if (as_json) {
    std::cout << list.dump() << "\n";
    return 0;
  }
  for (const auto& p : presets) std::cout << p.name << std::string(width + 2 - p.name.size(), ' ') << p.description << "\n";
  return 0;
}

int runInfo(const std::string& input, bool as_json) {
  VolumeDesc desc;
  desc.path = input;
  if (isSceneFile(input)) {
    Scene scene = loadScene(input, {});
    desc = scene.volume;
    resolveWithWarnings(scene.tf);
  }
  const std::filesystem::path& path = desc.path;
  Volume v = loadVolume(desc);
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
  // DICOM input: its series, the loaded one marked (the first, the largest, unless
  // volume.series picks another).
  std::vector<DicomSeriesInfo> series;
  if (readsAsDicom(desc)) series = listDicomSeries(path);
  if (!series.empty()) {
    info["series"] = json::array();
    for (std::size_t i = 0; i < series.size(); ++i) {
      const DicomSeriesInfo& s = series[i];
      const bool loaded = desc.series.empty() ? i == 0 : s.uid == desc.series;
      info["series"].push_back({{"uid", s.uid}, {"description", s.description}, {"modality", s.modality},
                                {"dims", {s.dims[0], s.dims[1], s.dims[2]}}, {"files", s.files}, {"loaded", loaded}});
    }
  }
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
  if (series.size() > 1) {
    std::cout << "series:    " << series.size() << " (volume.series picks one by UID; * = loaded)\n";
    for (const json& s : info["series"])
      std::cout << "  " << (s["loaded"].get<bool>() ? "* " : "  ") << s["uid"].get<std::string>() << "  \""
                << s["description"].get<std::string>() << "\"  " << s["modality"].get<std::string>() << "  "
                << s["dims"][0] << " x " << s["dims"][1] << " x " << s["dims"][2] << "  (" << s["files"] << " files)\n";
  }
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
  checkImageBudget(scene);  // before the volume is read (and uploaded)
  Volume volume = loadVolume(scene.volume);
  // For gl the EGL context and the volume upload are made once and serve every frame.
  SceneRenderer renderer(volume, parseRendererKind(opt.renderer), opt.threads, frames);
  // The voxels are in the texture now: without the host copy a gl render holds them once (on
  // llvmpipe both copies are in host memory; the 0.5 mm brain's is 35 MB).
  if (renderer.kind() == RendererKind::gl) volume.data = VoxelStorage();
  const ResolvedCamera start = resolveCamera(scene, volume);
  const bool progress_bar = opt.turntable > 0 && ::isatty(STDERR_FILENO);
  const auto began = std::chrono::steady_clock::now();
  for (int frame = 0; frame < frames; ++frame) {
    if (opt.turntable > 0) setSceneCamera(scene, turntableCamera(start, frame, frames));
    RenderStats stats;
    std::vector<std::string> warnings;  // the TF file's, said once
    Image image = renderer.render(scene, &stats, frame == 0 ? &warnings : nullptr);
    printWarnings(warnings);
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
  removeTemporaryOnSignal();  // Ctrl-C or kill during a write leaves no temporary file
  CLI::App app{"voxray: ray-marching volume renderer"};
  app.require_subcommand(1);

  std::string info_input;
  bool info_json = false;
  CLI::App* info = app.add_subcommand("info", "Print a volume's size, type, geometry and value range");
  info->add_option("INPUT", info_input, "volume file or folder, or a scene .json")->required();
  info->add_flag("--json", info_json, "print one JSON object");
  std::string max_memory;
  info->add_option("--max-memory", max_memory, kMaxMemoryHelp)->option_text("SIZE");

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
  render->add_option("--threads", render_options.threads, "worker threads (default: all)")->check(CLI::Range(1, kMaxRenderThreads));
  render->add_flag("--stats", render_options.stats, "print render statistics as one JSON line");
  render->add_option("--max-memory", max_memory, kMaxMemoryHelp)->option_text("SIZE");

  bool presets_json = false;
  CLI::App* presets = app.add_subcommand("presets", "List the shipped transfer-function presets (name, description)");
  presets->add_flag("--json", presets_json, "print one JSON array of {name, description, file}");

  ViewerOptions viewer_options;
  CLI::App* view = app.add_subcommand("view", "Open the interactive viewer");
  view->add_option("INPUT", viewer_options.input, "volume file or folder, or a scene .json");
  view->add_option("--screenshot", viewer_options.screenshot, "save the rendered image to this PNG, then quit");
  view->add_option("--quit-after-frames", viewer_options.quit_after_frames, "frames to render before the screenshot")
      ->check(CLI::Range(1, 100000));
  view->add_option("--renderer", viewer_options.renderer,
                   "auto (the CPU on a software OpenGL such as llvmpipe, else the GPU), gl or cpu")
      ->check(CLI::IsMember({"auto", "gl", "cpu"}));
  view->add_option("--max-memory", max_memory, kMaxMemoryHelp)->option_text("SIZE");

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
    applyMaxMemory(max_memory);
    if (*info) return runInfo(info_input, info_json);
    if (*render) return runRender(render_options);
    if (*presets) return runPresets(presets_json);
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
