#include "client/dashboard/dashboard_users.h"

#include <openssl/crypto.h>
#include <openssl/evp.h>
#include <openssl/rand.h>

#include <fstream>
#include <sstream>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/ascii.h"
#include "absl/strings/escaping.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "nlohmann/json.hpp"

namespace rubi::dashboard {
namespace {

constexpr char kScheme[] = "pbkdf2-sha256";
constexpr size_t kSaltBytes = 16, kKeyBytes = 32, kMaxPassword = 1024, kMaxFailureNames = 10000;

bool Derive(const std::string& password, const std::string& salt, int iterations,
            std::string* key) {
  key->assign(kKeyBytes, '\0');
  return PKCS5_PBKDF2_HMAC(password.data(), static_cast<int>(password.size()),
                           reinterpret_cast<const unsigned char*>(salt.data()),
                           static_cast<int>(salt.size()), iterations, EVP_sha256(),
                           static_cast<int>(key->size()),
                           reinterpret_cast<unsigned char*>(key->data())) == 1;
}

absl::StatusOr<std::string> ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat("cannot read ", path));
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

}  // namespace

absl::StatusOr<std::string> HashPassword(const std::string& password, int iterations) {
  if (iterations < kMinPbkdf2Iterations) {
    return absl::InvalidArgumentError(
        absl::StrCat("at least ", kMinPbkdf2Iterations, " PBKDF2 iterations"));
  }
  if (password.empty() || password.size() > kMaxPassword) {
    return absl::InvalidArgumentError(absl::StrCat("a password has 1 to ", kMaxPassword, " bytes"));
  }
  std::string salt(kSaltBytes, '\0'), key;
  if (RAND_bytes(reinterpret_cast<unsigned char*>(salt.data()), static_cast<int>(salt.size())) !=
          1 ||
      !Derive(password, salt, iterations, &key)) {
    return absl::InternalError("OpenSSL could not make a salt or derive the key");
  }
  return absl::StrCat(kScheme, "$", iterations, "$", absl::BytesToHexString(salt), "$",
                      absl::BytesToHexString(key));
}

bool VerifyPassword(const std::string& encoded, const std::string& password) {
  std::vector<std::string> parts = absl::StrSplit(encoded, '$');
  int iterations = 0;
  if (parts.size() != 4 || parts[0] != kScheme || !absl::SimpleAtoi(parts[1], &iterations) ||
      iterations < kMinPbkdf2Iterations || iterations > 100000000 ||
      parts[2].size() != 2 * kSaltBytes || parts[3].size() != 2 * kKeyBytes ||
      password.size() > kMaxPassword) {
    return false;
  }
  auto hex = [](const std::string& t) {
    return t.find_first_not_of("0123456789abcdef") == std::string::npos;
  };
  if (!hex(parts[2]) || !hex(parts[3])) return false;
  const std::string salt = absl::HexStringToBytes(parts[2]);
  const std::string expected = absl::HexStringToBytes(parts[3]);
  std::string key;
  if (!Derive(password, salt, iterations, &key)) return false;
  return CRYPTO_memcmp(key.data(), expected.data(), key.size()) == 0;
}

absl::StatusOr<std::unique_ptr<Users>> Users::Load(const std::string& path) {
  auto text = ReadFile(path);
  if (!text.ok()) return absl::NotFoundError(absl::StrCat("--users-file: cannot read ", path));
  nlohmann::json doc = nlohmann::json::parse(*text, nullptr, /*allow_exceptions=*/false);
  if (doc.is_discarded() || !doc.is_object() || !doc.contains("users") ||
      !doc["users"].is_array()) {
    return absl::InvalidArgumentError(absl::StrCat(
        path, ": not {\"users\": [{\"name\", \"password\", \"token_file\"}, ...]} JSON"));
  }
  const std::string dir =
      path.find('/') == std::string::npos ? std::string() : path.substr(0, path.rfind('/') + 1);
  auto users = std::unique_ptr<Users>(new Users());
  size_t index = 0;
  for (const nlohmann::json& u : doc["users"]) {
    ++index;
    const std::string where = absl::StrCat(path, ": user ", index);
    if (!u.is_object() || u.size() != 3 || !u.contains("name") || !u["name"].is_string() ||
        !u.contains("password") || !u["password"].is_string() || !u.contains("token_file") ||
        !u["token_file"].is_string()) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, ": needs exactly the string keys name, password, token_file"));
    }
    const std::string name = u["name"].get<std::string>();
    std::string token_file = u["token_file"].get<std::string>();
    if (name.empty() || name.size() > 128) {
      return absl::InvalidArgumentError(absl::StrCat(where, ": name has 1 to 128 characters"));
    }
    if (!absl::StartsWith(u["password"].get<std::string>(), std::string(kScheme) + "$")) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, " ('", name, "'): password is not a ", kScheme,
                       " hash (rubi-dashboard user-entry makes one; never a clear-text password)"));
    }
    if (!token_file.empty() && token_file.front() != '/') token_file = dir + token_file;
    auto token = ReadFile(token_file);
    if (!token.ok()) {
      return absl::NotFoundError(
          absl::StrCat(where, " ('", name, "'): cannot read token_file ", token_file));
    }
    const std::string t(absl::StripAsciiWhitespace(*token));
    if (t.empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, " ('", name, "'): token_file ", token_file, " is empty"));
    }
    if (!users->users_.emplace(name, User{u["password"].get<std::string>(), t}).second) {
      return absl::InvalidArgumentError(absl::StrCat(where, ": name '", name, "' twice"));
    }
  }
  auto dummy = HashPassword("no such user: a dummy to verify against", kDefaultPbkdf2Iterations);
  if (!dummy.ok()) return dummy.status();
  users->dummy_ = *dummy;
  return users;
}

absl::StatusOr<std::string> Users::Authenticate(const std::string& name,
                                                const std::string& password, absl::Time now) {
  const absl::Status wrong = absl::UnauthenticatedError("unknown user name or wrong password");
  {
    std::lock_guard<std::mutex> lock(mu_);
    auto f = failures_.find(name);
    if (f != failures_.end() && now < f->second.locked_until) {
      return absl::ResourceExhaustedError(
          absl::StrCat("too many failed sign-ins for this name; try again in ",
                       absl::ToInt64Seconds(f->second.locked_until - now) + 1, " s"));
    }
    if (running_ >= kMaxConcurrent) {
      return absl::UnavailableError("the dashboard is busy checking other sign-ins; try again");
    }
    ++running_;
  }
  auto it = users_.find(name);
  const bool known = it != users_.end();
  const bool ok = VerifyPassword(known ? it->second.password : dummy_, password) && known;
  std::lock_guard<std::mutex> lock(mu_);
  --running_;
  if (ok) {
    failures_.erase(name);
    return it->second.token;
  }
  if (failures_.size() >= kMaxFailureNames) {
    for (auto f = failures_.begin(); f != failures_.end();) {
      f = now >= f->second.locked_until ? failures_.erase(f) : std::next(f);
    }
  }
  if (failures_.size() < kMaxFailureNames) {
    Failures& f = failures_[name];
    if (++f.count >= kMaxFailures) {
      f.count = 0;
      f.locked_until = now + kLockout;
    }
  }
  return wrong;
}

}  // namespace rubi::dashboard
