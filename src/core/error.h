#pragma once
// Two tiers of failure (see docs/ARCHITECTURE.md):
//  - voxray::Error: bad input. The message names the file or key and the problem;
//    each front end catches it once and prints "voxray: error: <message>".
//  - VOXRAY_CHECK: a broken internal invariant; prints the condition and aborts.
#include <cstdio>
#include <cstdlib>
#include <stdexcept>
#include <string>

namespace voxray {

class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& message) : std::runtime_error(message) {}
};

// Prefixes a message with the file it is about ("FILE: message").
inline Error fileError(const std::string& file, const std::string& message) {
  return Error(file.empty() ? message : file + ": " + message);
}

}  // namespace voxray

#define VOXRAY_CHECK(cond)                                                        \
  do {                                                                            \
    if (!(cond)) {                                                                \
      std::fprintf(stderr, "voxray: internal error: %s:%d: check failed: %s\n",   \
                   __FILE__, __LINE__, #cond);                                    \
      std::abort();                                                               \
    }                                                                             \
  } while (0)
