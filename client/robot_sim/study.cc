#include "client/robot_sim/study.h"

#include <algorithm>
#include <numeric>
#include <random>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace rubi::robot_sim {
namespace fs = std::filesystem;
namespace {

struct ActivitySpec {
  const char* name;
  const char* kind;
};

// The dissertation's activities (chapter 2), minus two to keep the study short.
constexpr ActivitySpec kActivities[] = {
    {"Bus Song", "song"},       {"Monkey Song", "song"}, {"Give and Take", "give_and_take"},
    {"Animals", "game"},        {"Balloons", "game"},    {"Fruits", "game"},
    {"Transportation", "game"}, {"Photos", "game"}};

std::string YaleName(int subject) { return absl::StrFormat("subject%02d", subject); }

}  // namespace

absl::StatusOr<Study> MakeStudy(const StudyOptions& o) {
  const fs::path yale = o.shared_dir / "data/faces/yale/png";
  if (!fs::is_directory(yale)) {
    return absl::NotFoundError(absl::StrCat("Yale faces not found at ", yale.string(),
                                            " (pass --shared with the shared data folder)"));
  }
  if (o.children < 4 || o.children > 15) {
    return absl::InvalidArgumentError(
        absl::StrCat("--children must be in [4, 15] (Yale has 15 people), got ", o.children));
  }
  if (2 * (o.seek_pairs + o.avoid_pairs) > o.children) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%d seek + %d avoid pairs need %d children, have %d", o.seek_pairs,
                        o.avoid_pairs, 2 * (o.seek_pairs + o.avoid_pairs), o.children));
  }
  if (o.trials_per_activity < 1 || o.frames_per_attendee < 1 || !(o.trial_seconds > 1) ||
      !(o.attend_probability > 0 && o.attend_probability < 1) || o.gap_seconds < 0) {
    return absl::InvalidArgumentError(
        "need trials >= 1, frames >= 1, trial seconds > 1, gap >= 0, 0 < attend < 1");
  }
  std::mt19937_64 rng(o.seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);

  Study study;
  SessionScript& s = study.script;
  s.classroom = o.classroom;
  s.robot = o.robot;
  s.frames_dir = yale;
  std::vector<std::string> names;
  for (int c = 1; c <= o.children; ++c) {
    ScriptPerson p;
    p.name = YaleName(c);
    for (const char* cond : {"normal", "noglasses", "glasses", "centerlight", "leftlight",
                             "rightlight", "sleepy", "wink"}) {
      fs::path img = yale / absl::StrCat(p.name, ".", cond, ".png");
      if (fs::is_regular_file(img)) p.images.push_back(img.string());
    }
    names.push_back(p.name);
    s.enroll.push_back(std::move(p));
  }

  // Scripted pairs from a seeded shuffle of the children; the rest are free.
  std::vector<int> order(o.children);
  std::iota(order.begin(), order.end(), 0);
  std::shuffle(order.begin(), order.end(), rng);
  std::vector<int> partner(o.children, -1);
  std::vector<int> relation(o.children, 0);  // +1 seek, -1 avoid
  nlohmann::json seek = nlohmann::json::array(), avoid = nlohmann::json::array();
  for (int k = 0; k < o.seek_pairs + o.avoid_pairs; ++k) {
    const int a = order[2 * k], b = order[2 * k + 1];
    partner[a] = b;
    partner[b] = a;
    relation[a] = relation[b] = k < o.seek_pairs ? 1 : -1;
    (k < o.seek_pairs ? seek : avoid).push_back({names[std::min(a, b)], names[std::max(a, b)]});
  }

  // Smile probabilities spread over [0.1, 0.9], assigned in a seeded order.
  const int num_activities = static_cast<int>(std::size(kActivities));
  std::vector<double> smile(num_activities);
  std::vector<int> act_order(num_activities);
  std::iota(act_order.begin(), act_order.end(), 0);
  std::shuffle(act_order.begin(), act_order.end(), rng);
  nlohmann::json smile_json = nlohmann::json::object(), preference = nlohmann::json::array();
  for (int r = 0; r < num_activities; ++r) {
    const int a = act_order[r];
    smile[a] = 0.1 + 0.8 * r / (num_activities - 1);
    smile_json[kActivities[a].name] = smile[a];
    preference.push_back(kActivities[a].name);
  }

  // Trials interleaved (round-robin over activities) so time-of-day does not
  // confound the preference.
  nlohmann::json attendance = nlohmann::json::array();
  double t = 0.0;
  const char* cameras[] = {"cam-left", "cam-center", "cam-right"};
  for (int trial = 0; trial < o.trials_per_activity; ++trial) {
    for (int a = 0; a < num_activities; ++a) {
      ScriptActivity act;
      act.name = kActivities[a].name;
      act.kind = kActivities[a].kind;
      act.start = t;
      act.end = t + o.trial_seconds;
      t = act.end + o.gap_seconds;
      std::vector<bool> present(o.children, false);
      for (int c = 0; c < o.children; ++c) {
        if (relation[c] != 0 && partner[c] < c) continue;  // decided with the partner
        if (relation[c] == 1) {
          present[c] = present[partner[c]] = unit(rng) < o.attend_probability;
        } else if (relation[c] == -1) {
          const bool first = unit(rng) < 0.5;
          present[c] = first;
          present[partner[c]] = !first;
        } else {
          present[c] = unit(rng) < o.attend_probability;
        }
      }
      nlohmann::json who = nlohmann::json::array();
      for (int c = 0; c < o.children; ++c) {
        if (!present[c]) continue;
        who.push_back(names[c]);
        for (int f = 0; f < o.frames_per_attendee; ++f) {
          ScriptFrame frame;
          const bool happy = unit(rng) < smile[a];
          frame.file =
              (yale / absl::StrCat(names[c], happy ? ".happy.png" : ".normal.png")).string();
          frame.camera = cameras[(c + f) % 3];
          // Spread over the trial, never at its very end.
          frame.at =
              std::floor((f + unit(rng)) / o.frames_per_attendee * (o.trial_seconds - 1) * 10) / 10;
          act.frames.push_back(std::move(frame));
        }
      }
      std::sort(act.frames.begin(), act.frames.end(),
                [](const ScriptFrame& x, const ScriptFrame& y) { return x.at < y.at; });
      attendance.push_back({{"activity", act.name}, {"trial", trial}, {"present", who}});
      s.activities.push_back(std::move(act));
    }
  }
  study.truth = {{"classroom", o.classroom},
                 {"seed", o.seed},
                 {"seek", seek},
                 {"avoid", avoid},
                 {"smile_probability", smile_json},
                 {"preference", preference},
                 {"attendance", attendance}};
  if (auto st = ValidateSessionScript(s); !st.ok()) return st;
  return study;
}

SessionScript MakeDemoScript(const std::vector<std::string>& photos, const std::string& classroom,
                             const std::string& robot) {
  SessionScript s;
  s.classroom = classroom;
  s.robot = robot;
  if (!photos.empty()) s.frames_dir = fs::path(photos[0]).parent_path();
  // Two trials each of four activities, 30 s long; each activity shows a
  // fixed subset of the photos (so the same groups meet again), one frame
  // every 5 s rotating through the cameras.
  const ActivitySpec acts[] = {{"Bus Song", "song"},
                               {"Animals", "game"},
                               {"Give and Take", "give_and_take"},
                               {"Photos", "game"}};
  const int n = static_cast<int>(photos.size());
  double t = 0.0;
  for (int trial = 0; trial < 2; ++trial) {
    for (int a = 0; a < 4; ++a) {
      ScriptActivity act;
      act.name = acts[a].name;
      act.kind = acts[a].kind;
      act.start = t;
      act.end = t + 30.0;
      t = act.end + 5.0;
      for (int k = 0; k < 6 && n > 0; ++k) {
        ScriptFrame f;
        f.file = photos[(a + (k % 2) * (1 + trial)) % n];
        f.camera = k % 2 ? "cam-left" : "cam-right";
        f.at = 5.0 * k;
        act.frames.push_back(f);
      }
      s.activities.push_back(std::move(act));
    }
  }
  return s;
}

}  // namespace rubi::robot_sim
