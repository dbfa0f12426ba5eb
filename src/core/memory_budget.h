#pragma once
// The memory budget: the most bytes voxray allocates for one volume (its voxels plus any
// copy of them held at the same time) or for one picture. A header or an image size
// asking for more is refused before anything is allocated.
//
// Default: half of the physical memory. The other half is headroom for what the budget
// does not count (the operating system, other programs, the GL driver's own copy of an
// uploaded texture, the process's code and small buffers), so a volume that passes the
// check can still be loaded and rendered without swapping. `--max-memory SIZE` (CLI,
// viewer) and `voxray.set_max_memory` (Python) replace it. Header-only so that the core
// source list stays as it is.
#include <unistd.h>

#include <atomic>
#include <cctype>
#include <cstdint>
#include <cstdio>
#include <optional>
#include <string>

namespace voxray {

// Bytes of physical memory; 0 when the system does not say.
inline std::uint64_t physicalMemoryBytes() {
  const long pages = sysconf(_SC_PHYS_PAGES);
  const long pageSize = sysconf(_SC_PAGE_SIZE);
  if (pages <= 0 || pageSize <= 0) return 0;
  if (std::uint64_t(pages) > UINT64_MAX / std::uint64_t(pageSize)) return UINT64_MAX;
  return std::uint64_t(pages) * std::uint64_t(pageSize);
}

// Half of the physical memory, or 4 GiB where the system does not report it.
inline std::uint64_t defaultMemoryBudget() {
  const std::uint64_t physical = physicalMemoryBytes();
  return physical > 0 ? physical / 2 : std::uint64_t(4) << 30;
}

namespace detail {
inline std::atomic<std::uint64_t> memory_budget_override{0};  // 0: the default
}

// The budget in force. setMemoryBudget(0) restores the default.
inline std::uint64_t memoryBudget() {
  const std::uint64_t set = detail::memory_budget_override.load(std::memory_order_relaxed);
  return set > 0 ? set : defaultMemoryBudget();
}
inline void setMemoryBudget(std::uint64_t bytes) {
  detail::memory_budget_override.store(bytes, std::memory_order_relaxed);
}

// "1.5 GiB", "512.0 MiB", "4096 bytes".
inline std::string formatBytes(std::uint64_t bytes) {
  char text[64];
  if (bytes >= (std::uint64_t(1) << 30))
    std::snprintf(text, sizeof text, "%.1f GiB", double(bytes) / double(std::uint64_t(1) << 30));
  else if (bytes >= (std::uint64_t(1) << 20))
    std::snprintf(text, sizeof text, "%.1f MiB", double(bytes) / double(std::uint64_t(1) << 20));
  else
    std::snprintf(text, sizeof text, "%llu bytes", static_cast<unsigned long long>(bytes));
  return text;
}

// For messages: "need 2.0 GiB, more than the memory budget of 1.0 GiB (--max-memory raises
// it)" where `bytes` exceed the budget; empty where they fit.
inline std::string overBudget(std::uint64_t bytes) {
  const std::uint64_t budget = memoryBudget();
  if (bytes <= budget) return {};
  return "need " + formatBytes(bytes) + ", more than the memory budget of " + formatBytes(budget) +
         " (--max-memory raises it)";
}

// Parses a size for --max-memory: decimal digits, then optionally one of K, M, G, T
// (powers of 1024, either case), optionally followed by B or iB: "4096", "512M", "2G",
// "2GiB". Nothing else is accepted (no sign, blank, fraction or zero); nullopt then, or
// when the value does not fit 64 bits.
inline std::optional<std::uint64_t> parseByteSize(const std::string& text) {
  std::size_t i = 0;
  std::uint64_t value = 0;
  while (i < text.size() && std::isdigit(static_cast<unsigned char>(text[i]))) {
    const std::uint64_t digit = std::uint64_t(text[i] - '0');
    if (value > (UINT64_MAX - digit) / 10) return std::nullopt;
    value = value * 10 + digit;
    ++i;
  }
  if (i == 0 || value == 0) return std::nullopt;
  int shift = 0;
  if (i < text.size()) {
    switch (std::toupper(static_cast<unsigned char>(text[i]))) {
      case 'K': shift = 10; break;
      case 'M': shift = 20; break;
      case 'G': shift = 30; break;
      case 'T': shift = 40; break;
      default: return std::nullopt;
    }
    ++i;
    std::string rest = text.substr(i);
    for (char& ch : rest) ch = char(std::toupper(static_cast<unsigned char>(ch)));
    if (!rest.empty() && rest != "B" && rest != "IB") return std::nullopt;
  }
  if (shift > 0 && value > (UINT64_MAX >> shift)) return std::nullopt;
  return value << shift;
}

}  // namespace voxray
