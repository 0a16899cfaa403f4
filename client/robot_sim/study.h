// Session generators for rubi-robot-sim.
//
// MakeStudy: a scripted classroom study on the Yale faces (15 people, each
// with a "normal" and a "happy" photo). Seeded and deterministic: the same
// options give the same script and truth. The script fixes
// - who attends each trial (independently with `attend_probability`, except
//   the scripted pairs): a "seek" pair always attends together or not at all
//   (chance-corrected RUBIGram ~ +p(1 - p) > 0), an "avoid" pair never
//   attends together (exactly one of the two comes: ~ -1/4 < 0);
// - which activities make the children smile: activity a has a smile
//   probability; each frame of an attendee shows their happy photo with that
//   probability, else their normal one. The truth's preference order is the
//   order of those probabilities.
// Every child is enrolled with their photos except "happy" (so the smiles
// are recognised from unseen images, as in a real classroom).
//
// MakeDemoScript: a short session from the face-api demo photos (group
// photos), for a fresh machine: activities showing the photos in turn.
#ifndef RUBI_CLIENT_ROBOT_SIM_STUDY_H_
#define RUBI_CLIENT_ROBOT_SIM_STUDY_H_

#include <cstdint>
#include <filesystem>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "client/robot_sim/session_script.h"
#include "nlohmann/json.hpp"

namespace rubi::robot_sim {

struct StudyOptions {
  std::filesystem::path shared_dir = "../shared";
  std::string classroom = "study-classroom";
  std::string robot = "rubi-study";
  int children = 12;  // Yale subjects 1..children (at most 15)
  int trials_per_activity = 3;
  double trial_seconds = 60.0;
  double gap_seconds = 10.0;  // idle between activities (not recorded)
  int frames_per_attendee = 2;
  double attend_probability = 0.5;
  int seek_pairs = 2;
  int avoid_pairs = 2;
  uint64_t seed = 1;
};

struct Study {
  SessionScript script;
  // {"seek": [[name, name], ...], "avoid": [...],
  //  "smile_probability": {activity: p}, "preference": [least ... most liked],
  //  "attendance": {activity trial index: [names]}}
  nlohmann::json truth;
};

absl::StatusOr<Study> MakeStudy(const StudyOptions& options);

// `photos`: the demo images. Each activity shows a fixed pair of them, so the
// people in those photos (enrolled from crops by `rubi-robot-sim demo`) meet
// again across trials.
SessionScript MakeDemoScript(const std::vector<std::string>& photos, const std::string& classroom,
                             const std::string& robot);

}  // namespace rubi::robot_sim

#endif  // RUBI_CLIENT_ROBOT_SIM_STUDY_H_
