#pragma once
// Internal: parsing JSON as the core's readers do it -- with a nesting limit (a file of arrays
// nested thousands deep is no calibration; without the limit it overflows the stack).
#include <elmcal/core/error.hpp>

#include <nlohmann/json.hpp>

#include <string>

namespace elmcal::detail {

//! The deepest nesting a file of the core may have (a calibration file needs 6).
constexpr int kMaxJsonDepth = 64;

//! Parse `text`; \throws InputError "<source>: ..." for invalid JSON or nesting deeper than kMaxJsonDepth.
inline nlohmann::json parse_json(const std::string& text, const std::string& source) {
  try {
    return nlohmann::json::parse(text, [&](int depth, nlohmann::json::parse_event_t, nlohmann::json&) {
      if (depth > kMaxJsonDepth)
        throw InputError(source + ": nested deeper than " + std::to_string(kMaxJsonDepth) + " levels: not a file of elmcal");
      return true;
    });
  } catch (const nlohmann::json::parse_error& e) {
    throw InputError(source + ": not valid JSON (truncated or corrupt) at byte " + std::to_string(e.byte));
  } catch (const nlohmann::json::exception& e) {  // e.g. a number that overflows a double (1e999)
    throw InputError(source + ": not valid JSON: " + e.what());
  }
}

}  // namespace elmcal::detail
