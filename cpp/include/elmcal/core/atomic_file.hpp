#pragma once
//! \file atomic_file.hpp
//! The one file writer of the C++ core: a file is written as one unit or not at all.
//! - A regular file (or a new one) goes through a temporary file in the same folder (fsync,
//!   rename): on any failure the old file is left as it was, and no temporary file remains.
//! - A symlink is followed: its target is written as above, and the link keeps pointing there.
//! - A device or a FIFO is written through (it cannot be replaced): a failure such as ENOSPC
//!   is named.
//! Errors are elmcal::Error "cannot write <what> '<path>': <reason>".
#include <string>

namespace elmcal {

class AtomicFile {
 public:
  //! Opens `path` for writing. \throws Error naming the path and the reason.
  AtomicFile(const std::string& path, const std::string& what);
  ~AtomicFile();  //!< without commit(): nothing of this write remains
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;
  //! Appends bytes. \throws Error (ENOSPC, EFBIG, EIO, ...), named.
  void write(const std::string& bytes);
  //! Makes the file what was written: flush, fsync and rename (regular files). \throws Error.
  void commit();
  //! The path actually written (a symlink's target).
  const std::string& target() const noexcept { return target_; }
  //! The temporary file being written (empty when writing through: a device or FIFO), for a signal
  //! handler that must remove it (unlink is async-signal-safe; this object's destructor is not run).
  const std::string& temporary() const noexcept { return tmp_; }

 private:
  [[noreturn]] void fail(int err);
  std::string path_, what_, target_, tmp_;
  int fd_ = -1;
  bool through_ = false, done_ = false;
};

//! The whole text as one file (AtomicFile), with SIGTERM, SIGINT, SIGHUP and SIGQUIT held back
//! while it runs (a kill lands before or after it). \throws Error "cannot write <what> '<path>': <reason>".
void write_file_atomic(const std::string& path, const std::string& text, const std::string& what);

}  // namespace elmcal
