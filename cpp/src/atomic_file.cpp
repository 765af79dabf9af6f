#include "atomic_file.hpp"

#include <elmcal/core/error.hpp>

#include <fcntl.h>
#include <pthread.h>
#include <signal.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <climits>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <fstream>
#include <sstream>

namespace elmcal {

namespace {

// The file a path names: itself, or the end of its chain of symlinks (relative links resolved
// against their own folder). At most 40 links (the kernel's limit).
std::string follow_links(const std::string& path) {
  std::string p = path;
  for (int hops = 0; hops < 40; ++hops) {
    struct stat st {};
    if (::lstat(p.c_str(), &st) != 0 || !S_ISLNK(st.st_mode)) return p;
    char buf[PATH_MAX];
    const ssize_t n = ::readlink(p.c_str(), buf, sizeof buf - 1);
    if (n < 0) return p;
    buf[n] = '\0';
    std::string next(buf);
    if (next.empty() || next[0] != '/') {
      const auto slash = p.rfind('/');
      next = (slash == std::string::npos ? std::string() : p.substr(0, slash + 1)) + next;
    }
    p = next;
  }
  errno = ELOOP;
  return p;
}

}  // namespace

AtomicFile::AtomicFile(const std::string& path, const std::string& what) : path_(path), what_(what) {
  target_ = follow_links(path);
  struct stat st {};
  const bool exists = ::stat(target_.c_str(), &st) == 0;
  if (exists && S_ISDIR(st.st_mode)) {
    errno = EISDIR;
    fail(EISDIR);
  }
  through_ = exists && !S_ISREG(st.st_mode);  // a device, a FIFO, a socket: written through
  if (through_) {
    fd_ = ::open(target_.c_str(), O_WRONLY | O_CLOEXEC);
  } else {
    tmp_ = target_ + ".tmp." + std::to_string(::getpid());
    fd_ = ::open(tmp_.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0666);  // the umask applies
    if (fd_ >= 0 && exists) (void)::fchmod(fd_, st.st_mode & 07777);   // an existing file keeps its mode
  }
  if (fd_ < 0) {
    const int err = errno;
    tmp_.clear();
    fail(err);
  }
}

AtomicFile::~AtomicFile() {
  if (fd_ >= 0) ::close(fd_);
  if (!done_ && !tmp_.empty()) ::unlink(tmp_.c_str());
}

void AtomicFile::fail(int err) {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
  if (!tmp_.empty()) ::unlink(tmp_.c_str());
  tmp_.clear();
  done_ = true;
  throw Error("cannot write " + what_ + " '" + path_ + "': " + std::strerror(err ? err : EIO));
}

void AtomicFile::write(const std::string& bytes) {
  std::size_t off = 0;
  while (off < bytes.size()) {
    const ssize_t n = ::write(fd_, bytes.data() + off, bytes.size() - off);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) fail(n < 0 ? errno : ENOSPC);
    off += static_cast<std::size_t>(n);
  }
}

void AtomicFile::commit() {
  if (!through_ && ::fsync(fd_) != 0 && errno != EINVAL) fail(errno);
  const int fd = fd_;
  fd_ = -1;
  if (::close(fd) != 0) fail(errno);
  if (!through_ && std::rename(tmp_.c_str(), target_.c_str()) != 0) fail(errno);
  done_ = true;
}

namespace {

// Termination signals held back while a one-shot write runs (then delivered): a kill lands before
// the write or after it, never between the temporary file and the rename.
class SignalsDeferred {
 public:
  SignalsDeferred() {
    sigset_t set;
    sigemptyset(&set);
    for (int s : {SIGTERM, SIGINT, SIGHUP, SIGQUIT}) sigaddset(&set, s);
    ok_ = pthread_sigmask(SIG_BLOCK, &set, &old_) == 0;
  }
  ~SignalsDeferred() {
    if (ok_) pthread_sigmask(SIG_SETMASK, &old_, nullptr);
  }
  SignalsDeferred(const SignalsDeferred&) = delete;
  SignalsDeferred& operator=(const SignalsDeferred&) = delete;

 private:
  sigset_t old_;
  bool ok_ = false;
};

}  // namespace

void write_file_atomic(const std::string& path, const std::string& text, const std::string& what) {
  const SignalsDeferred deferred;
  AtomicFile f(path, what);
  f.write(text);
  f.commit();
}

namespace detail {

std::string read_file(const std::string& path, const std::string& what) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error("cannot open " + what + " '" + path + "'");
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::string now_utc() {
  const std::time_t t = std::time(nullptr);
  char buf[32];
  std::tm tm{};
  gmtime_r(&t, &tm);
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

}  // namespace detail

}  // namespace elmcal
