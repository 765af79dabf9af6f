#pragma once
// Internal: reading whole files and the time stamp; the writer is public (elmcal/atomic_file.hpp).
#include <elmcal/core/atomic_file.hpp>

#include <string>

namespace elmcal::detail {

using elmcal::write_file_atomic;
//! The whole file as bytes. \throws Error "cannot open <what> '<path>'".
std::string read_file(const std::string& path, const std::string& what);
//! ISO 8601 UTC time now.
std::string now_utc();

}  // namespace elmcal::detail
