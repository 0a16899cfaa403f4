// A classroom session script for rubi-robot-sim (format: docs/robot-simulator.md).
//
// Contract:
// - LoadSessionScript parses YAML (yaml-cpp exceptions are caught and become
//   INVALID_ARGUMENT naming the file, line and key) and validates it as a
//   whole before anything is sent: activity kinds, 0 <= start < end,
//   activities of the (single) robot not overlapping, frame offsets inside
//   their activity, frame files existing, camera ids non-empty.
// - Times are seconds from the session start. Frame `at` is seconds from
//   its activity's start. Relative paths resolve against `frames_dir`, which
//   itself resolves against the script's folder.
// - BuildTimeline orders what the robot does: at equal times an activity
//   ends before the next one starts, and starts before its frames.
// - WriteSessionScript emits the same format (used by the generators).
#ifndef RUBI_CLIENT_ROBOT_SIM_SESSION_SCRIPT_H_
#define RUBI_CLIENT_ROBOT_SIM_SESSION_SCRIPT_H_

#include <filesystem>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace rubi::robot_sim {

struct ScriptFrame {
  std::string file;  // resolved path
  std::string camera = "cam0";
  double at = 0.0;  // seconds from the activity start
};

struct ScriptActivity {
  std::string name;
  std::string kind;  // song | game | give_and_take | idle
  double start = 0.0, end = 0.0;
  std::vector<ScriptFrame> frames;
};

struct ScriptPerson {
  std::string name;
  std::vector<std::string> images;  // resolved paths
  bool crops = false;               // images are tight face crops (ORL)
};

struct SessionScript {
  std::string classroom = "demo-classroom";
  std::string robot = "rubi-1";
  std::filesystem::path frames_dir;
  std::vector<ScriptPerson> enroll;
  std::vector<ScriptActivity> activities;
  double duration() const;  // end of the last activity
};

absl::StatusOr<SessionScript> LoadSessionScript(const std::filesystem::path& path);
absl::Status ValidateSessionScript(const SessionScript& script);
// Paths are written relative to frames_dir when they lie under it.
absl::Status WriteSessionScript(const SessionScript& script, const std::filesystem::path& path);

struct TimelineEvent {
  enum Type { kEnd = 0, kStart = 1, kFrame = 2 } type;
  double time = 0.0;  // seconds from the session start
  size_t activity = 0;
  size_t frame = 0;  // for kFrame
};
std::vector<TimelineEvent> BuildTimeline(const SessionScript& script);

}  // namespace rubi::robot_sim

#endif  // RUBI_CLIENT_ROBOT_SIM_SESSION_SCRIPT_H_
