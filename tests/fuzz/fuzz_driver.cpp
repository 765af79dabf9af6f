// A bounded, deterministic stand-in for libFuzzer's main, so that every fuzz target also runs in
// the ordinary (GCC) test suite: each file of the kept corpus, then `runs` mutants of them.
//   fuzz_x CORPUS_DIR [runs] [seed]
// The mutations are the ones that found the crashes of issue #11: byte flips and random bytes,
// truncation, deletion, duplication of a chunk (deep nesting), splicing two inputs, and
// replacing a number with a hostile one (1e999, nan, -0, 0x4b0, 99999999999, ...).
// `make fuzz` builds the same targets with clang and -fsanitize=fuzzer for coverage-guided runs.
#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <csignal>
#include <chrono>
#include <cctype>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>
#include <string>
#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size);

namespace {

// On a crash, the input that caused it is written to crash-input.bin (as libFuzzer does).
const std::string* g_current = nullptr;

extern "C" void on_crash(int sig) {
  if (g_current) {
    const int fd = ::open("crash-input.bin", O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fd >= 0) {
      (void)!::write(fd, g_current->data(), g_current->size());
      ::close(fd);
    }
    static const char msg[] = "fuzz driver: crashed; the input is in crash-input.bin\n";
    (void)!::write(2, msg, sizeof msg - 1);
  }
  std::signal(sig, SIG_DFL);
  std::raise(sig);
}

void run(const std::string& s) {
  g_current = &s;
  LLVMFuzzerTestOneInput(reinterpret_cast<const std::uint8_t*>(s.data()), s.size());
  g_current = nullptr;
}

const char* const kHostile[] = {"1e999", "-1e999", "nan", "inf", "-0", "0x4b0", "99999999999", "1e-320",
                                "1.7976931348623157e308", "", "\"", "[", "{", "<a>", "\xff\xfe", "1,2,3,",
                                "9223372036854775808", "-2147483649", "1e200 1e200 1e200"};

std::string mutate(const std::vector<std::string>& corpus, std::mt19937_64& rng) {
  auto pick = [&](std::size_t n) { return n ? std::uniform_int_distribution<std::size_t>(0, n - 1)(rng) : 0; };
  std::string s = corpus[pick(corpus.size())];
  const int rounds = 1 + static_cast<int>(pick(4));
  for (int r = 0; r < rounds; ++r) {
    const std::size_t n = s.size();
    switch (pick(8)) {
      case 0:  // flip a bit
        if (n) s[pick(n)] ^= static_cast<char>(1u << pick(8));
        break;
      case 1:  // a random byte
        if (n) s[pick(n)] = static_cast<char>(pick(256));
        break;
      case 2:  // truncate
        s.resize(pick(n + 1));
        break;
      case 3: {  // delete a chunk
        const std::size_t at = pick(n + 1), len = std::min(n - at, pick(64) + 1);
        s.erase(at, len);
        break;
      }
      case 4: {  // duplicate a chunk many times (deep nesting, huge lines)
        const std::size_t at = pick(n + 1), len = std::min(n - at, pick(32) + 1);
        const std::string chunk = s.substr(at, len);
        std::string rep;
        for (std::size_t k = 0, times = 1 + pick(400); k < times; ++k) rep += chunk;
        s.insert(at, rep);
        break;
      }
      case 5: {  // splice with another input
        const std::string& o = corpus[pick(corpus.size())];
        s = s.substr(0, pick(n + 1)) + o.substr(pick(o.size() + 1));
        break;
      }
      default: {  // replace a number with a hostile token
        std::vector<std::size_t> starts;
        for (std::size_t i = 0; i < n; ++i)
          if ((s[i] >= '0' && s[i] <= '9') && (i == 0 || !(s[i - 1] >= '0' && s[i - 1] <= '9') )) starts.push_back(i);
        const char* h = kHostile[pick(std::size(kHostile))];
        if (starts.empty()) {
          s.insert(pick(n + 1), h);
          break;
        }
        const std::size_t at = starts[pick(starts.size())];
        std::size_t end = at;
        while (end < n && (std::isdigit(static_cast<unsigned char>(s[end])) || s[end] == '.' || s[end] == 'e' ||
                           s[end] == '-' || s[end] == '+'))
          ++end;
        s.replace(at, end - at, h);
      }
    }
  }
  if (s.size() > (1u << 20)) s.resize(1u << 20);
  return s;
}

std::string read_all(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: %s CORPUS_DIR [runs] [seed]\n", argv[0]);
    return 2;
  }
  const long runs = argc > 2 ? std::strtol(argv[2], nullptr, 10) : 10000;
  std::mt19937_64 rng(argc > 3 ? std::strtoull(argv[3], nullptr, 10) : 1);
  std::vector<std::string> corpus;
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator(argv[1], ec))
    if (e.is_regular_file()) corpus.push_back(read_all(e.path()));
  if (ec || corpus.empty()) {
    std::fprintf(stderr, "%s: no corpus files in '%s'\n", argv[0], argv[1]);
    return 2;
  }
  std::sort(corpus.begin(), corpus.end());  // directory order is not deterministic
  const auto t0 = std::chrono::steady_clock::now();
  for (int sig : {SIGABRT, SIGSEGV, SIGBUS, SIGFPE, SIGILL}) std::signal(sig, on_crash);
  for (const auto& s : corpus) run(s);
  for (long i = 0; i < runs; ++i) run(mutate(corpus, rng));
  const double sec = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("%s: %zu corpus files + %ld mutants, no crash, %.1f s (%.0f execs/s)\n", argv[0], corpus.size(), runs,
              sec, static_cast<double>(corpus.size() + static_cast<std::size_t>(runs)) / sec);
  return 0;
}
