// A small seeded, structure-aware mutation harness for the fuzz tests
// (tests/fuzz/*_fuzz_test.cc). It runs with gcc in CI (no libFuzzer needed):
// every test loops a bounded number of iterations, each drawing its input from
// an RNG seeded by (RUBI_FUZZ_SEED, iteration), and asserts the property
// every untrusted-input API promises: no crash or hang, and the result is OK
// or one of the status codes its header allows, with a non-empty message.
//
// Environment:
//   RUBI_FUZZ_SEED   base seed (default 1; "random" draws one and prints it)
//   RUBI_FUZZ_ITERS  iterations per test (default: the test's CI count)
//   RUBI_FUZZ_ONLY   run only this iteration (replays one input exactly for
//                    stateless targets; stateful ones note it in their test)
// A failure prints the line that replays it. A single input taking longer than
// RUBI_FUZZ_HANG_SECONDS (default 20) is a hang: the watchdog prints the
// replay line and aborts.
#ifndef RUBI_TESTS_FUZZ_FUZZ_UTIL_H_
#define RUBI_TESTS_FUZZ_FUZZ_UTIL_H_

#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <initializer_list>
#include <limits>
#include <mutex>
#include <random>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "gtest/gtest.h"

namespace rubi::fuzz {

struct FuzzParams {
  uint64_t seed = 1;
  int iters = 0;
  int only = -1;  // >= 0: just this iteration
};

inline FuzzParams Params(int default_iters) {
  FuzzParams p;
  p.iters = default_iters;
  if (const char* s = std::getenv("RUBI_FUZZ_SEED"); s != nullptr && *s != '\0') {
    if (std::string_view(s) == "random") {
      p.seed = std::random_device{}();
      std::printf("RUBI_FUZZ_SEED=random drew seed %llu\n",
                  static_cast<unsigned long long>(p.seed));
    } else {
      p.seed = std::strtoull(s, nullptr, 10);
    }
  }
  if (const char* s = std::getenv("RUBI_FUZZ_ITERS"); s != nullptr && *s != '\0') {
    p.iters = std::atoi(s);
  }
  if (const char* s = std::getenv("RUBI_FUZZ_ONLY"); s != nullptr && *s != '\0') {
    p.only = std::atoi(s);
  }
  return p;
}

inline std::string ReplayLine(const FuzzParams& p, int iter) {
  return absl::StrCat("replay: RUBI_FUZZ_SEED=", p.seed, " RUBI_FUZZ_ITERS=", iter + 1,
                      " (or RUBI_FUZZ_ONLY=", iter, ") ",
                      ::testing::UnitTest::GetInstance()->current_test_info()->test_suite_name(),
                      ".", ::testing::UnitTest::GetInstance()->current_test_info()->name());
}

// Aborts the process (with the replay line) when one iteration runs too long.
class Watchdog {
 public:
  explicit Watchdog(const FuzzParams& p) : params_(p) {
    const char* s = std::getenv("RUBI_FUZZ_HANG_SECONDS");
    limit_ = std::chrono::seconds(s != nullptr ? std::atoi(s) : 20);
    thread_ = std::thread([this] { Loop(); });
  }
  ~Watchdog() {
    {
      std::lock_guard<std::mutex> l(mu_);
      stop_ = true;
    }
    cv_.notify_all();
    thread_.join();
  }
  void Begin(int iter) {
    std::lock_guard<std::mutex> l(mu_);
    iter_ = iter;
    since_ = std::chrono::steady_clock::now();
  }

 private:
  void Loop() {
    std::unique_lock<std::mutex> l(mu_);
    while (!stop_) {
      cv_.wait_for(l, std::chrono::milliseconds(200));
      if (iter_ >= 0 && std::chrono::steady_clock::now() - since_ > limit_) {
        std::fprintf(stderr,
                     "FUZZ HANG: iteration %d ran longer than %lld s; replay: RUBI_FUZZ_SEED=%llu "
                     "RUBI_FUZZ_ONLY=%d\n",
                     iter_, static_cast<long long>(limit_.count()),
                     static_cast<unsigned long long>(params_.seed), iter_);
        std::fflush(stderr);
        std::abort();
      }
    }
  }

  FuzzParams params_;
  std::chrono::seconds limit_;
  std::mutex mu_;
  std::condition_variable cv_;
  bool stop_ = false;
  int iter_ = -1;
  std::chrono::steady_clock::time_point since_;
  std::thread thread_;
};

// Runs body(iter, rng) for every iteration, one RNG per iteration derived
// from (seed, iter), so RUBI_FUZZ_ONLY=i draws exactly the input of run i.
// Stops early after the first failing iteration (the rest would be noise).
template <typename Body>
void ForEachIteration(const FuzzParams& p, Body body) {
  Watchdog dog(p);
  for (int i = 0; i < p.iters; ++i) {
    if (p.only >= 0 && i != p.only) continue;
    dog.Begin(i);
    std::seed_seq seq{static_cast<uint32_t>(p.seed), static_cast<uint32_t>(p.seed >> 32),
                      static_cast<uint32_t>(i)};
    std::mt19937_64 rng(seq);
    try {
      body(i, rng);
    } catch (const std::exception& e) {
      ADD_FAILURE() << "uncaught exception: " << e.what();
    }
    if (::testing::Test::HasFailure()) {
      ADD_FAILURE() << ReplayLine(p, i);
      return;
    }
  }
}

// Hex of the first bytes, for failure messages.
inline std::string HexPrefix(std::string_view s, size_t n = 48) {
  std::string out;
  static const char* kHex = "0123456789abcdef";
  for (size_t i = 0; i < std::min(n, s.size()); ++i) {
    out += kHex[static_cast<unsigned char>(s[i]) >> 4];
    out += kHex[static_cast<unsigned char>(s[i]) & 15];
  }
  return absl::StrCat(out, s.size() > n ? "..." : "", " (", s.size(), " bytes)");
}

// OK, or a code from `allowed` with a non-empty message.
inline ::testing::AssertionResult StatusAllowed(const absl::Status& s,
                                                std::initializer_list<absl::StatusCode> allowed) {
  if (s.ok()) return ::testing::AssertionSuccess();
  bool listed = false;
  for (absl::StatusCode c : allowed) listed |= c == s.code();
  if (!listed) {
    std::vector<std::string> names;
    for (absl::StatusCode c : allowed) names.push_back(absl::StatusCodeToString(c));
    return ::testing::AssertionFailure()
           << "status " << s << " is not OK nor one of " << absl::StrJoin(names, ", ");
  }
  if (s.message().empty()) {
    return ::testing::AssertionFailure()
           << "status " << absl::StatusCodeToString(s.code()) << " has an empty message";
  }
  return ::testing::AssertionSuccess();
}

inline size_t Below(std::mt19937_64& rng, size_t n) {
  return n == 0 ? 0 : static_cast<size_t>(rng() % n);
}
inline bool Coin(std::mt19937_64& rng, double p = 0.5) {
  return std::uniform_real_distribution<double>(0, 1)(rng) < p;
}
template <typename T>
const T& Pick(std::mt19937_64& rng, const std::vector<T>& v) {
  return v[Below(rng, v.size())];
}

// Floats that break naive arithmetic: NaN, infinities, denormals, extremes,
// signed zero, and ordinary values.
inline double InterestingDouble(std::mt19937_64& rng) {
  using L = std::numeric_limits<double>;
  static const double kValues[] = {0.0,
                                   -0.0,
                                   1.0,
                                   -1.0,
                                   0.5,
                                   L::quiet_NaN(),
                                   -L::quiet_NaN(),
                                   L::infinity(),
                                   -L::infinity(),
                                   L::denorm_min(),
                                   -L::denorm_min(),
                                   L::min(),
                                   L::max(),
                                   L::lowest(),
                                   L::epsilon(),
                                   std::numeric_limits<float>::denorm_min(),
                                   std::numeric_limits<float>::max(),
                                   1e-300,
                                   1e300,
                                   3.14159265358979,
                                   6.3,
                                   -6.3,
                                   2147483648.0,
                                   9.3e18,
                                   1e-7};
  if (Coin(rng, 0.7)) return kValues[Below(rng, std::size(kValues))];
  return std::uniform_real_distribution<double>(-10, 10)(rng);
}
inline float InterestingFloat(std::mt19937_64& rng) {
  return static_cast<float>(InterestingDouble(rng));
}

inline int64_t InterestingInt(std::mt19937_64& rng) {
  using L = std::numeric_limits<int64_t>;
  static const int64_t kValues[] = {
      0,        1,        -1,           2,          3,           7,          255,
      256,      65535,    65536,        2147483647, -2147483648, 4294967295, 4294967296,
      L::max(), L::min(), L::max() - 1, 1700000000, 253402300800};
  if (Coin(rng, 0.8)) return kValues[Below(rng, std::size(kValues))];
  return static_cast<int64_t>(rng());
}

// Strings that identifiers get wrong: empty, huge, NUL and control bytes,
// invalid UTF-8, SQL and format metacharacters, near-miss ids.
inline std::string InterestingString(std::mt19937_64& rng, const std::vector<std::string>& valid) {
  static const std::vector<std::string> kValues = {"",
                                                   " ",
                                                   std::string("a\0b", 3),
                                                   "\xff\xfe\xfd",
                                                   "\xc3\x28",
                                                   "%s%n%d",
                                                   "'; DROP TABLE sightings; --",
                                                   "p_",
                                                   "p_0",
                                                   "p_-1",
                                                   "p_99999999999999999999",
                                                   "s_1",
                                                   "a_1",
                                                   "a_",
                                                   "ep_",
                                                   "ep_00000000000000000000000000000000",
                                                   "ep_ZZZZZZZZZZZZZZZZZZZZZZZZZZZZZZZZ",
                                                   "\n",
                                                   "room1",
                                                   "../../etc/passwd"};
  const size_t k = Below(rng, 10);
  if (k < 4 && !valid.empty()) {
    std::string s = Pick(rng, valid);
    // Near miss of a valid value: one byte changed, cut, or extended.
    if (!s.empty()) {
      switch (Below(rng, 3)) {
        case 0:
          s[Below(rng, s.size())] = static_cast<char>(rng());
          break;
        case 1:
          s.resize(Below(rng, s.size()));
          break;
        default:
          s.push_back(static_cast<char>(rng()));
      }
    }
    return s;
  }
  if (k < 6 && !valid.empty()) return Pick(rng, valid);
  if (k == 6)
    return std::string(Below(rng, 3) == 0 ? 1 << 20 : 300, static_cast<char>('a' + Below(rng, 26)));
  if (k == 7) {
    std::string s(Below(rng, 40), '\0');
    for (char& c : s) c = static_cast<char>(rng());
    return s;
  }
  return Pick(rng, kValues);
}

// Byte-level mutation of `input`: 1..4 of bit flips, boundary bytes,
// truncation, erasure, insertion, duplication, splicing with another corpus
// entry, big-endian 16/32-bit boundary values (length and size fields), and
// dictionary tokens.
inline std::string MutateBytes(std::mt19937_64& rng, std::string s,
                               const std::vector<std::string>& corpus = {},
                               const std::vector<std::string>& dictionary = {}) {
  const int ops = 1 + static_cast<int>(Below(rng, 4));
  for (int op = 0; op < ops; ++op) {
    const size_t n = s.size();
    switch (Below(rng, 10)) {
      case 0:  // bit flip
        if (n > 0) s[Below(rng, n)] ^= static_cast<char>(1 << Below(rng, 8));
        break;
      case 1: {  // boundary byte
        static const unsigned char kBytes[] = {0x00, 0x01, 0x7F, 0x80, 0xFE, 0xFF};
        if (n > 0) s[Below(rng, n)] = static_cast<char>(kBytes[Below(rng, std::size(kBytes))]);
        break;
      }
      case 2:  // truncate
        s.resize(Below(rng, n + 1));
        break;
      case 3:  // erase a range
        if (n > 0) {
          size_t at = Below(rng, n);
          s.erase(at, 1 + Below(rng, std::min<size_t>(n - at, 64)));
        }
        break;
      case 4: {  // insert random bytes
        std::string ins(1 + Below(rng, 16), '\0');
        for (char& c : ins) c = static_cast<char>(rng());
        s.insert(Below(rng, n + 1), ins);
        break;
      }
      case 5:  // duplicate a range
        if (n > 0) {
          size_t at = Below(rng, n);
          std::string piece = s.substr(at, 1 + Below(rng, std::min<size_t>(n - at, 256)));
          s.insert(Below(rng, n + 1), piece);
        }
        break;
      case 6:  // splice with another input
        if (!corpus.empty()) {
          const std::string& other = Pick(rng, corpus);
          size_t cut = Below(rng, n + 1);
          size_t from = Below(rng, other.size() + 1);
          s = s.substr(0, cut) + other.substr(from);
        }
        break;
      case 7: {  // 16- or 32-bit big-endian boundary value (length fields)
        static const uint32_t kValues[] = {0,          1,          2,          0x7F,
                                           0xFF,       0x7FFF,     0x8000,     0xFFFF,
                                           0x7FFFFFFF, 0x80000000, 0xFFFFFFFF, 0x10000};
        const uint32_t v = kValues[Below(rng, std::size(kValues))];
        const size_t width = Coin(rng) ? 2 : 4;
        if (n >= width) {
          size_t at = Below(rng, n - width + 1);
          for (size_t b = 0; b < width; ++b) {
            s[at + b] = static_cast<char>(v >> (8 * (width - 1 - b)));
          }
        }
        break;
      }
      case 8:  // dictionary token
        if (!dictionary.empty()) s.insert(Below(rng, n + 1), Pick(rng, dictionary));
        break;
      default: {  // overwrite a run with one byte
        if (n > 0) {
          size_t at = Below(rng, n);
          size_t len = 1 + Below(rng, std::min<size_t>(n - at, 32));
          std::memset(s.data() + at, static_cast<int>(rng() & 0xFF), len);
        }
        break;
      }
    }
  }
  return s;
}

}  // namespace rubi::fuzz

#endif  // RUBI_TESTS_FUZZ_FUZZ_UTIL_H_
