// The token side of rubid's credentials, shared by rubid (server/auth.h) and
// `rubictl credential new`, with no gRPC in it: roles, SHA-256 of a token,
// hex, fresh random tokens and the credentials-file line for one entry.
// A token is 32 bytes from OpenSSL's RAND_bytes written as 64 lowercase hex
// digits; the file stores only its SHA-256 (hex), never the token.
#ifndef RUBI_SERVER_CREDENTIAL_H_
#define RUBI_SERVER_CREDENTIAL_H_

#include <array>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"

namespace rubi::server {

enum class Role { kRobot, kTeacher, kAdmin };
const char* RoleName(Role role);
// INVALID_ARGUMENT "role 'x' is not one of robot, teacher, admin".
absl::StatusOr<Role> ParseRole(std::string_view name);

using Sha256 = std::array<uint8_t, 32>;
Sha256 HashToken(std::string_view token);
std::string ToHex(const Sha256& digest);
// 64 hex digits (either case) -> digest; INVALID_ARGUMENT otherwise.
absl::StatusOr<Sha256> ParseSha256Hex(std::string_view hex);
// 32 random bytes from RAND_bytes as 64 lowercase hex digits.
absl::StatusOr<std::string> NewToken();

// `- {name: "N", role: R, token_sha256: H}` and a newline: one list entry of
// a credentials file; `classrooms` / `robots` add its scope (server/caller.h).
std::string CredentialEntryYaml(const std::string& name, Role role, const Sha256& token_sha256,
                                const std::vector<std::string>& classrooms = {},
                                const std::vector<std::string>& robots = {});

}  // namespace rubi::server

#endif  // RUBI_SERVER_CREDENTIAL_H_
