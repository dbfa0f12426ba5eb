#pragma once
// A JSON value as text for an error message. Plain json::dump throws (type_error 316) on a
// string that is not valid UTF-8 — found by fuzz/fuzz_scene — so a bad byte in a scene or
// TF file would end the program instead of giving the one-line error; this replaces such
// bytes, and cuts long values so that the message stays one readable line.
#include <string>

#include <nlohmann/json.hpp>

namespace voxray {

inline std::string jsonText(const nlohmann::json& value) {
  constexpr std::size_t kMost = 80;
  std::string text = value.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
  if (text.size() > kMost) text = text.substr(0, kMost) + "...";
  return text;
}

}  // namespace voxray
