// Per-role credentials on rubid's API (docs/configuration.md, "Credentials").
//
// Contract:
// - A credentials file is a YAML list of {name, role, token_sha256,
//   classrooms, robots}; rubid keeps only the SHA-256 of each token, so the
//   file is not a secret (the tokens are, and live only with the clients).
//   `rubictl credential new` makes an entry. `classrooms` / `robots` (an id
//   or a list) are the entry's scope (server/caller.h): omitted on a robot or
//   teacher entry means every classroom / robot, as before scopes existed,
//   and rubid warns about each such entry at startup; on an admin entry they
//   are refused.
// - A caller sends `authorization: Bearer <token>`. Check() hashes the token
//   and compares it with every stored hash in constant time (no early exit,
//   so timing does not tell which entry, if any, came close).
// - Roles: robot, teacher, admin. Audience kRobot (the robot's calls:
//   ActiveRecognition episodes, Perception, Classroom Start/EndActivity)
//   admits robot and admin; kTeacher (People, Analytics: children's
//   identities and derived data, and ListActivities) admits teacher and
//   admin; kAnyRole (GetModelInfo) admits any known credential. Health and
//   reflection are never checked.
// - Answers: no/garbled metadata or an unknown token -> UNAUTHENTICATED; a
//   known credential of the wrong role -> PERMISSION_DENIED naming the
//   credential, its role and the roles the method needs. Admit() returns the
//   admitted Caller; the engines check its scope against the request's
//   classroom / robot (or the classroom of the person, sighting or activity
//   it names) and answer PERMISSION_DENIED naming the missing scope. Denials are logged
//   with the credential's name (never the token) and counted in
//   rubi_auth_denied_total{reason}.
// - An Authenticator made by Open() checks nothing (loopback development
//   daemons; see ValidateAuthExposure in server/config.h).
// gRPC C++ 1.51 server interceptors cannot reject a call and
// AuthMetadataProcessor only runs with TLS, hence an explicit check at the
// top of each handler (the Deny* helpers keep that to one line).
// Thread-safe after construction (immutable).
#ifndef RUBI_SERVER_AUTH_H_
#define RUBI_SERVER_AUTH_H_

#include <array>
#include <cstdint>
#include <memory>
#include <set>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "grpcpp/grpcpp.h"
#include "server/caller.h"
#include "server/credential.h"
#include "server/metrics.h"
#include "server/status.h"

namespace rubi::server {

// kAdmin (rubi.v1.Admin: purges, exports, the audit log) admits admin only.
enum class Audience { kRobot, kTeacher, kAnyRole, kAdmin };
bool Admits(Audience audience, Role role);
// "robot or admin" etc., for messages.
const char* AudienceRoles(Audience audience);

struct Credential {
  std::string name;
  Role role = Role::kRobot;
  Sha256 token_sha256{};
  // Scope (server/caller.h); empty = all (unscoped entries of old files).
  std::set<std::string> classrooms;
  std::set<std::string> robots;
};

// Parses a credentials file's text; messages start with `origin` and name
// the entry (1-based index and name) and the key at fault.
absl::StatusOr<std::vector<Credential>> ParseCredentials(const std::string& yaml_text,
                                                         const std::string& origin);

class Authenticator {
 public:
  static absl::StatusOr<std::unique_ptr<Authenticator>> FromFile(const std::string& path,
                                                                 Metrics* metrics);
  static std::unique_ptr<Authenticator> FromCredentials(std::vector<Credential> credentials,
                                                        Metrics* metrics);
  // Checks nothing.
  static std::unique_ptr<Authenticator> Open();

  bool enabled() const { return enabled_; }
  const std::vector<Credential>& credentials() const { return credentials_; }

  // `method` is "rubi.v1.People/ListPeople" (for messages and logs).
  absl::Status Check(const grpc::ServerContextBase& context, Audience audience,
                     std::string_view method) const;
  // Same, on the value of the authorization header (nullptr: absent).
  absl::Status CheckHeader(const std::string* authorization, Audience audience,
                           std::string_view method) const;
  // Check() and, when admitted, who the caller is and where it may act
  // (Caller::Unrestricted() when credentials are off).
  absl::StatusOr<Caller> Admit(const grpc::ServerContextBase& context, Audience audience,
                               std::string_view method) const;
  absl::StatusOr<Caller> AdmitHeader(const std::string* authorization, Audience audience,
                                     std::string_view method) const;

 private:
  Authenticator(bool enabled, std::vector<Credential> credentials, Metrics* metrics)
      : enabled_(enabled), credentials_(std::move(credentials)), metrics_(metrics) {}

  bool enabled_;
  std::vector<Credential> credentials_;
  Metrics* metrics_;
};

// A finished default reactor when the caller is denied, else nullptr:
//   if (auto* r = DenyUnary(*auth_, context, Audience::kTeacher, "...")) return r;
grpc::ServerUnaryReactor* DenyUnary(const Authenticator& auth, grpc::CallbackServerContext* context,
                                    Audience audience, std::string_view method);

// Finishes the call's default reactor with `status` (not OK) and returns it:
//   auto caller = auth_->Admit(*context, Audience::kTeacher, "...");
//   if (!caller.ok()) return FinishDenied(context, caller.status());
grpc::ServerUnaryReactor* FinishDenied(grpc::CallbackServerContext* context,
                                       const absl::Status& status);

// For synchronous handlers: the check as a grpc::Status (OK when admitted):
//   if (grpc::Status a = Authorize(*auth_, *ctx, Audience::kTeacher, "..."); !a.ok()) return a;
grpc::Status Authorize(const Authenticator& auth, const grpc::ServerContextBase& context,
                       Audience audience, std::string_view method);

// A bidi reactor that finishes at once with `status` and deletes itself.
template <typename Req, typename Resp>
class RejectedBidiReactor final : public grpc::ServerBidiReactor<Req, Resp> {
 public:
  explicit RejectedBidiReactor(const absl::Status& status) { this->Finish(ToGrpcStatus(status)); }
  void OnDone() override { delete this; }
};

// The stream equivalent of DenyUnary.
template <typename Req, typename Resp>
grpc::ServerBidiReactor<Req, Resp>* DenyBidi(const Authenticator& auth,
                                             grpc::CallbackServerContext* context,
                                             Audience audience, std::string_view method) {
  absl::Status s = auth.Check(*context, audience, method);
  if (s.ok()) return nullptr;
  return new RejectedBidiReactor<Req, Resp>(s);
}

}  // namespace rubi::server

#endif  // RUBI_SERVER_AUTH_H_
