#include <elmcal/core/version.hpp>

namespace elmcal {

const char* version() noexcept { return ELMCAL_VERSION; }

}  // namespace elmcal
