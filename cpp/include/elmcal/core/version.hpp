#pragma once
//! \file version.hpp
//! The library's version (from the VERSION file at the top of the source tree).

namespace elmcal {

//! "MAJOR.MINOR.PATCH" of the library this program runs with.
const char* version() noexcept;

}  // namespace elmcal
