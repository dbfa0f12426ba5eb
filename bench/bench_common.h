#pragma once
// Shared by the bench programs.
#include <string>
#include <vector>

namespace voxray::bench {

// "--size WxH" as the scene settings image.width / image.height (applied like --set).
inline void appendSizeSettings(const std::string& size, std::vector<std::string>& settings) {
  if (size.empty()) return;
  auto x = size.find('x');
  settings.push_back("image.width=" + size.substr(0, x));
  settings.push_back("image.height=" + (x == std::string::npos ? std::string("0") : size.substr(x + 1)));
}

}  // namespace voxray::bench
