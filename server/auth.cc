#include "server/auth.h"

#include <openssl/crypto.h>

#include <exception>
#include <fstream>
#include <set>
#include <sstream>

#include "absl/strings/ascii.h"
#include "absl/strings/str_format.h"
#include "spdlog/spdlog.h"
#include "yaml-cpp/yaml.h"

namespace rubi::server {
namespace {

constexpr std::string_view kBearer = "bearer ";
// Ids in a scope follow the service's id rules (letters, digits, "-_.").
constexpr size_t kMaxScopeIdLength = 64;
constexpr size_t kMaxScopeIds = 1000;

// A scope key: absent -> empty (all), one id, or a list of ids.
absl::StatusOr<std::set<std::string>> ScopeList(const YAML::Node& node, const char* key) {
  std::set<std::string> out;
  if (!node) return out;
  auto add = [&](const YAML::Node& item) -> absl::Status {
    if (!item.IsScalar() || item.Scalar().empty() || item.Scalar().size() > kMaxScopeIdLength) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "'%s' must be an id or a list of ids of 1 to %d characters", key, kMaxScopeIdLength));
    }
    for (char ch : item.Scalar()) {
      if (!absl::ascii_isalnum(static_cast<unsigned char>(ch)) && ch != '-' && ch != '_' &&
          ch != '.') {
        return absl::InvalidArgumentError(
            absl::StrFormat("'%s' has an id with a character other than letters, digits, "
                            "'-', '_' and '.'",
                            key));
      }
    }
    out.insert(item.Scalar());
    return absl::OkStatus();
  };
  if (node.IsSequence()) {
    if (node.size() == 0) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "'%s' is an empty list; omit the key for all, or name at least one", key));
    }
    if (node.size() > kMaxScopeIds) {
      return absl::InvalidArgumentError(
          absl::StrFormat("'%s' lists more than %d ids", key, kMaxScopeIds));
    }
    for (const auto& item : node) {
      if (absl::Status s = add(item); !s.ok()) return s;
    }
  } else if (absl::Status s = add(node); !s.ok()) {
    return s;
  }
  return out;
}

}  // namespace

bool Admits(Audience audience, Role role) {
  switch (audience) {
    case Audience::kRobot:
      return role == Role::kRobot || role == Role::kAdmin;
    case Audience::kTeacher:
      return role == Role::kTeacher || role == Role::kAdmin;
    case Audience::kAnyRole:
      return true;
    case Audience::kAdmin:
      return role == Role::kAdmin;
  }
  return false;
}

const char* AudienceRoles(Audience audience) {
  switch (audience) {
    case Audience::kRobot:
      return "robot or admin";
    case Audience::kTeacher:
      return "teacher or admin";
    case Audience::kAnyRole:
      return "any role";
    case Audience::kAdmin:
      return "admin";
  }
  return "?";
}

absl::StatusOr<std::vector<Credential>> ParseCredentials(const std::string& yaml_text,
                                                         const std::string& origin) {
  YAML::Node root;
  try {
    root = YAML::Load(yaml_text);
  } catch (const YAML::Exception& e) {
    return absl::InvalidArgumentError(absl::StrFormat("%s: %s", origin, e.what()));
  }
  if (!root.IsSequence()) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s: must be a YAML list of {name, role, token_sha256} entries (rubictl credential new "
        "prints one)",
        origin));
  }
  std::vector<Credential> out;
  std::set<std::string> names;
  std::set<Sha256> hashes;
  for (size_t i = 0; i < root.size(); ++i) {
    const YAML::Node entry = root[i];
    auto bad = [&](const std::string& what) {
      std::string who = absl::StrFormat("entry %d", i + 1);
      if (entry.IsMap() && entry["name"] && entry["name"].IsScalar()) {
        who += absl::StrFormat(" (name '%s')", entry["name"].Scalar());
      }
      return absl::InvalidArgumentError(absl::StrFormat("%s: %s: %s", origin, who, what));
    };
    if (!entry.IsMap()) return bad("must be a mapping with keys name, role, token_sha256");
    for (const auto& kv : entry) {
      // as<std::string>() throws on a key that is itself a list or mapping.
      if (!kv.first.IsScalar()) {
        return bad("has a key that is a list or mapping (valid keys: name, role, token_sha256)");
      }
      const std::string key = kv.first.Scalar();
      if (key != "name" && key != "role" && key != "token_sha256" && key != "classrooms" &&
          key != "robots") {
        return bad(absl::StrFormat(
            "unknown key '%s' (valid: name, role, token_sha256, classrooms, robots)", key));
      }
    }
    for (const char* key : {"name", "role", "token_sha256"}) {
      if (!entry[key] || !entry[key].IsScalar() || entry[key].Scalar().empty()) {
        return bad(absl::StrFormat("'%s' is missing or empty", key));
      }
    }
    Credential c;
    c.name = entry["name"].Scalar();
    auto role = ParseRole(entry["role"].Scalar());
    if (!role.ok()) return bad(std::string(role.status().message()));
    c.role = *role;
    for (const char* key : {"classrooms", "robots"}) {
      auto ids = ScopeList(entry[key], key);
      if (!ids.ok()) return bad(std::string(ids.status().message()));
      (std::string_view(key) == "classrooms" ? c.classrooms : c.robots) = *std::move(ids);
    }
    if (c.role == Role::kAdmin && (!c.classrooms.empty() || !c.robots.empty())) {
      return bad(
          "an admin acts on every classroom; remove 'classrooms' / 'robots' or use role "
          "teacher");
    }
    if (c.role == Role::kTeacher && !c.robots.empty()) {
      return bad("'robots' applies to robot credentials only");
    }
    auto hash = ParseSha256Hex(entry["token_sha256"].Scalar());
    if (!hash.ok()) return bad(std::string(hash.status().message()));
    c.token_sha256 = *hash;
    if (!names.insert(c.name).second) return bad("the name is used by an earlier entry");
    if (!hashes.insert(c.token_sha256).second) {
      return bad("token_sha256 equals an earlier entry's (one token per credential)");
    }
    out.push_back(std::move(c));
  }
  if (out.empty()) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s: has no credentials; add one with `rubictl credential new --name N --role R`", origin));
  }
  return out;
}

absl::StatusOr<std::unique_ptr<Authenticator>> Authenticator::FromFile(const std::string& path,
                                                                       Metrics* metrics) {
  std::ifstream in(path);
  if (!in) {
    return absl::NotFoundError(absl::StrFormat(
        "cannot read credentials file %s (auth.credentials_file / --credentials-file)", path));
  }
  std::stringstream text;
  text << in.rdbuf();
  auto creds = ParseCredentials(text.str(), path);
  if (!creds.ok()) return creds.status();
  return FromCredentials(*std::move(creds), metrics);
}

std::unique_ptr<Authenticator> Authenticator::FromCredentials(std::vector<Credential> credentials,
                                                              Metrics* metrics) {
  for (const Credential& c : credentials) {
    if (c.role == Role::kAdmin || !c.classrooms.empty()) continue;
    spdlog::warn(
        "credential '{}' ({}) has no 'classrooms': it may act in every classroom; add "
        "`classrooms: [...]`{} to its entry (docs/security.md)",
        c.name, RoleName(c.role), c.role == Role::kRobot ? " and `robots: [...]`" : "");
  }
  return std::unique_ptr<Authenticator>(new Authenticator(true, std::move(credentials), metrics));
}

std::unique_ptr<Authenticator> Authenticator::Open() {
  return std::unique_ptr<Authenticator>(new Authenticator(false, {}, nullptr));
}

absl::Status Authenticator::Check(const grpc::ServerContextBase& context, Audience audience,
                                  std::string_view method) const {
  return Admit(context, audience, method).status();
}

absl::Status Authenticator::CheckHeader(const std::string* authorization, Audience audience,
                                        std::string_view method) const {
  return AdmitHeader(authorization, audience, method).status();
}

absl::StatusOr<Caller> Authenticator::Admit(const grpc::ServerContextBase& context,
                                            Audience audience, std::string_view method) const {
  if (!enabled_) return Caller::Unrestricted();
  const auto& md = context.client_metadata();
  auto it = md.find("authorization");
  std::string value;
  if (it != md.end()) value.assign(it->second.data(), it->second.size());
  return AdmitHeader(it != md.end() ? &value : nullptr, audience, method);
}

absl::StatusOr<Caller> Authenticator::AdmitHeader(const std::string* authorization,
                                                  Audience audience,
                                                  std::string_view method) const {
  if (!enabled_) return Caller::Unrestricted();
  auto deny = [&](AuthDenial reason, absl::Status status, std::string_view who) {
    if (metrics_ != nullptr) metrics_->AuthDenied(reason);
    spdlog::warn("denied {} ({}): {}", method, who, std::string(status.message()));
    return status;
  };
  if (authorization == nullptr || authorization->size() <= kBearer.size() ||
      absl::AsciiStrToLower(authorization->substr(0, kBearer.size())) != kBearer) {
    return deny(
        AuthDenial::kMissing,
        absl::UnauthenticatedError(absl::StrFormat(
            "%s needs credentials: missing 'authorization: Bearer <token>' metadata", method)),
        "no credential");
  }
  const std::string token(
      absl::StripAsciiWhitespace(absl::string_view(*authorization).substr(kBearer.size())));
  const Sha256 presented = HashToken(token);
  const Credential* match = nullptr;
  for (const Credential& c : credentials_) {
    // Every entry is compared in full so the time does not depend on which matched.
    const bool equal =
        CRYPTO_memcmp(c.token_sha256.data(), presented.data(), presented.size()) == 0;
    if (equal) match = &c;
  }
  if (match == nullptr) {
    return deny(AuthDenial::kUnknownToken,
                absl::UnauthenticatedError(
                    absl::StrFormat("%s: unknown token (not in rubid's credentials file)", method)),
                "unknown token");
  }
  if (!Admits(audience, match->role)) {
    std::string_view service = method.substr(0, method.find('/'));
    return deny(AuthDenial::kRole,
                absl::PermissionDeniedError(
                    absl::StrFormat("credential '%s' has role %s; %s needs %s", match->name,
                                    RoleName(match->role), service, AudienceRoles(audience))),
                "credential '" + match->name + "'");
  }
  return Caller(match->name, match->role, match->classrooms, match->robots);
}

grpc::ServerUnaryReactor* DenyUnary(const Authenticator& auth, grpc::CallbackServerContext* context,
                                    Audience audience, std::string_view method) {
  absl::Status s = auth.Check(*context, audience, method);
  if (s.ok()) return nullptr;
  return FinishDenied(context, s);
}

grpc::ServerUnaryReactor* FinishDenied(grpc::CallbackServerContext* context,
                                       const absl::Status& status) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  reactor->Finish(ToGrpcStatus(status));
  return reactor;
}

grpc::Status Authorize(const Authenticator& auth, const grpc::ServerContextBase& context,
                       Audience audience, std::string_view method) {
  return ToGrpcStatus(auth.Check(context, audience, method));
}

}  // namespace rubi::server
