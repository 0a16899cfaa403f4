#include "server/credential.h"

#include <openssl/rand.h>
#include <openssl/sha.h>

#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"

namespace rubi::server {
namespace {

int HexValue(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

}  // namespace

const char* RoleName(Role role) {
  switch (role) {
    case Role::kRobot:
      return "robot";
    case Role::kTeacher:
      return "teacher";
    case Role::kAdmin:
      return "admin";
  }
  return "?";
}

absl::StatusOr<Role> ParseRole(std::string_view name) {
  if (name == "robot") return Role::kRobot;
  if (name == "teacher") return Role::kTeacher;
  if (name == "admin") return Role::kAdmin;
  return absl::InvalidArgumentError(
      absl::StrFormat("role '%s' is not one of robot, teacher, admin", name));
}

Sha256 HashToken(std::string_view token) {
  Sha256 out{};
  SHA256(reinterpret_cast<const unsigned char*>(token.data()), token.size(), out.data());
  return out;
}

std::string ToHex(const Sha256& digest) {
  static constexpr char kDigits[] = "0123456789abcdef";
  std::string hex;
  hex.reserve(digest.size() * 2);
  for (uint8_t b : digest) {
    hex.push_back(kDigits[b >> 4]);
    hex.push_back(kDigits[b & 0xf]);
  }
  return hex;
}

absl::StatusOr<Sha256> ParseSha256Hex(std::string_view hex) {
  if (hex.size() != 64) {
    return absl::InvalidArgumentError(
        absl::StrFormat("token_sha256 must be 64 hex digits, got %d characters", hex.size()));
  }
  Sha256 out{};
  for (size_t i = 0; i < out.size(); ++i) {
    const int hi = HexValue(hex[2 * i]), lo = HexValue(hex[2 * i + 1]);
    if (hi < 0 || lo < 0) {
      return absl::InvalidArgumentError(
          absl::StrFormat("token_sha256 has a non-hex character at position %d", 2 * i + 1));
    }
    out[i] = static_cast<uint8_t>(hi << 4 | lo);
  }
  return out;
}

absl::StatusOr<std::string> NewToken() {
  Sha256 bytes{};  // 32 random bytes; the type only gives the size
  if (RAND_bytes(bytes.data(), static_cast<int>(bytes.size())) != 1) {
    return absl::InternalError("OpenSSL RAND_bytes failed to produce a token");
  }
  return ToHex(bytes);
}

std::string CredentialEntryYaml(const std::string& name, Role role, const Sha256& token_sha256,
                                const std::vector<std::string>& classrooms,
                                const std::vector<std::string>& robots) {
  std::string scope;
  if (!classrooms.empty()) scope += ", classrooms: [" + absl::StrJoin(classrooms, ", ") + "]";
  if (!robots.empty()) scope += ", robots: [" + absl::StrJoin(robots, ", ") + "]";
  return absl::StrFormat("- {name: \"%s\", role: %s, token_sha256: %s%s}\n", name, RoleName(role),
                         ToHex(token_sha256), scope);
}

}  // namespace rubi::server
