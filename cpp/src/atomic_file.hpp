#pragma once
// Internal: the one atomic file writer of the C++ core (temporary file in the same
// folder, fsync, rename). On any failure the target is left as it was.
#include <string>

namespace elmcal::detail {

//! \throws Error "cannot write <what> '<path>': <reason>".
void write_file_atomic(const std::string& path, const std::string& text, const std::string& what);
//! The whole file as bytes. \throws Error "cannot open <what> '<path>'".
std::string read_file(const std::string& path, const std::string& what);
//! ISO 8601 UTC time now.
std::string now_utc();

}  // namespace elmcal::detail
