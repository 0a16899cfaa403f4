// Who is calling and where they may act: the scope half of a credential
// (docs/security.md, "Roles and scopes"), with no gRPC in it so the engines
// can check it.
//
// Contract:
// - A credential names its role and its scope. Robots: the robot ids they may
//   act as and the classrooms they may write into; teachers: their
//   classrooms; admins: everything (a scope on an admin entry is refused when
//   the credentials file is parsed). An empty list means "all" only for
//   entries written before scopes existed: rubid warns about each unscoped
//   robot or teacher entry at startup (server/auth.h).
// - Caller::Check* answer PERMISSION_DENIED naming the credential and the
//   scope it lacks ("credential 'rubi-2' may act in classrooms [room-2]; not
//   in classroom 'room-1'"); they never name what another classroom holds.
// - Caller::Unrestricted() is the caller of a daemon running without
//   credentials (loopback development), and of in-process tools.
// Value type; thread-compatible.
#ifndef RUBI_SERVER_CALLER_H_
#define RUBI_SERVER_CALLER_H_

#include <set>
#include <string>
#include <string_view>

#include "absl/status/status.h"
#include "server/credential.h"

namespace rubi::server {

class Caller {
 public:
  // An empty set means every classroom / robot.
  Caller(std::string name, Role role, std::set<std::string> classrooms,
         std::set<std::string> robots)
      : name_(std::move(name)),
        role_(role),
        classrooms_(std::move(classrooms)),
        robots_(std::move(robots)) {}

  // The caller of a daemon without credentials: all classrooms and robots.
  static Caller Unrestricted(std::string name = "(no credentials)") {
    return Caller(std::move(name), Role::kAdmin, {}, {});
  }

  // The credential's name (audit log, messages); never a token.
  const std::string& name() const { return name_; }
  Role role() const { return role_; }
  bool all_classrooms() const { return classrooms_.empty(); }
  // Empty when all_classrooms().
  const std::set<std::string>& classrooms() const { return classrooms_; }

  bool AllowsClassroom(std::string_view classroom) const {
    return classrooms_.empty() || classrooms_.count(std::string(classroom)) > 0;
  }
  bool AllowsRobot(std::string_view robot) const {
    return robots_.empty() || robots_.count(std::string(robot)) > 0;
  }
  // OK, or PERMISSION_DENIED naming the caller, its classrooms and `classroom`.
  absl::Status CheckClassroom(std::string_view classroom) const;
  absl::Status CheckRobot(std::string_view robot) const;

 private:
  std::string name_;
  Role role_;
  std::set<std::string> classrooms_;
  std::set<std::string> robots_;
};

}  // namespace rubi::server

#endif  // RUBI_SERVER_CALLER_H_
