// Fuzz target: elmcal-controller's target reader. Bad lines are collected; only a bad header may
// throw, and only elmcal::Error. Every target it returns must be finite.
#include "targets.hpp"

#include <elmcal/core/error.hpp>

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <sstream>
#include <string>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  std::istringstream in(std::string(reinterpret_cast<const char*>(data), size));
  try {
    const auto file = elmcal::controller::read_targets(in);
    for (const auto& t : file.targets)
      if (!t.T.matrix().allFinite() || !t.q_seed.allFinite()) std::abort();  // a non-finite target got through
  } catch (const elmcal::Error&) {
  }
  return 0;
}
