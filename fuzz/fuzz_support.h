#pragma once
// Shared by the libFuzzer harnesses: the loaders take paths, so each input is written to a
// file in a per-process folder (/tmp/voxray-fuzz-PID/, removed at exit) and loaded from
// there. voxray::Error is the expected way to refuse bad input and is swallowed; anything
// else (a crash, a sanitizer report, another exception escaping, an allocation past
// -malloc_limit_mb) is a finding that libFuzzer reports.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>

#include "core/error.h"

namespace voxray::fuzz {

// The per-process scratch folder, created on first use.
inline const std::filesystem::path& scratchDir() {
  static const std::filesystem::path dir = [] {
    std::filesystem::path d = std::filesystem::temp_directory_path() / ("voxray-fuzz-" + std::to_string(::getpid()));
    std::filesystem::remove_all(d);
    std::filesystem::create_directories(d);
    std::atexit([] {
      std::error_code ec;
      std::filesystem::remove_all(scratchDir(), ec);
    });
    return d;
  }();
  return dir;
}

inline std::filesystem::path writeFile(const std::filesystem::path& path, const void* data, std::size_t size) {
  std::filesystem::create_directories(path.parent_path());
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(static_cast<const char*>(data), std::streamsize(size));
  out.close();
  if (!out) std::abort();  // the harness itself failed: not a finding in voxray
  return path;
}

inline std::filesystem::path writeInput(const std::string& name, const std::uint8_t* data, std::size_t size) {
  return writeFile(scratchDir() / name, data, size);
}

// Runs `f`, swallowing voxray::Error (bad input refused as it should be).
template <typename F>
void expectOnlyVoxrayErrors(F&& f) {
  try {
    f();
  } catch (const voxray::Error&) {
  }
}

inline bool startsWith(const std::uint8_t* data, std::size_t size, std::string_view prefix) {
  return size >= prefix.size() && std::string_view(reinterpret_cast<const char*>(data), prefix.size()) == prefix;
}

}  // namespace voxray::fuzz
