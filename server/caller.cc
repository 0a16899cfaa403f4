#include "server/caller.h"

#include "absl/strings/escaping.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"

namespace rubi::server {
namespace {

// A client-supplied id in a message: escaped (no forged lines) and cut.
std::string Quoted(std::string_view value) {
  constexpr size_t kMax = 64;
  std::string shown =
      absl::CHexEscape(absl::string_view(value.data(), std::min(value.size(), kMax)));
  if (value.size() > kMax) shown += "...";
  return "'" + shown + "'";
}

}  // namespace

absl::Status Caller::CheckClassroom(std::string_view classroom) const {
  if (AllowsClassroom(classroom)) return absl::OkStatus();
  return absl::PermissionDeniedError(
      absl::StrFormat("credential '%s' may act in classrooms [%s]; not in classroom %s", name_,
                      absl::StrJoin(classrooms_, ", "), Quoted(classroom)));
}

absl::Status Caller::CheckRobot(std::string_view robot) const {
  if (AllowsRobot(robot)) return absl::OkStatus();
  return absl::PermissionDeniedError(
      absl::StrFormat("credential '%s' may act as robots [%s]; not as robot %s", name_,
                      absl::StrJoin(robots_, ", "), Quoted(robot)));
}

}  // namespace rubi::server
