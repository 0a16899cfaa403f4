// Small helpers the server harnesses share (tests/support): errno as a
// Status, a whole file as a string, and a free loopback port.
#ifndef RUBI_TESTS_SUPPORT_PROCESS_UTIL_H_
#define RUBI_TESTS_SUPPORT_PROCESS_UTIL_H_

#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace rubi::testing {

// INTERNAL "<what>: <strerror(errno)>".
absl::Status ErrnoError(const std::string& what);
// The file's bytes; empty when it cannot be read.
std::string ReadWholeFile(const std::string& path);
// A port that was free on 127.0.0.1 a moment ago (bind port 0, release):
// another process may take it before the caller binds it, so callers retry.
absl::StatusOr<int> PickFreeLoopbackPort();

}  // namespace rubi::testing

#endif  // RUBI_TESTS_SUPPORT_PROCESS_UTIL_H_
