#include "client/robot_sim/session_script.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <set>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "yaml-cpp/yaml.h"

namespace rubi::robot_sim {
namespace fs = std::filesystem;
namespace {

std::string Resolve(const fs::path& base, const std::string& p) {
  fs::path path(p);
  return (path.is_absolute() ? path : base / path).lexically_normal().string();
}

std::string Relative(const fs::path& base, const std::string& p) {
  fs::path rel = fs::path(p).lexically_relative(base);
  if (rel.empty() || *rel.begin() == "..") return p;
  return rel.string();
}

absl::Status CheckKeys(const YAML::Node& node, const std::set<std::string>& allowed,
                       const std::string& where) {
  for (const auto& kv : node) {
    const std::string key = kv.first.as<std::string>();
    if (!allowed.count(key)) {
      return absl::InvalidArgumentError(absl::StrCat(where, ": unknown key '", key, "'"));
    }
  }
  return absl::OkStatus();
}

}  // namespace

double SessionScript::duration() const {
  double d = 0.0;
  for (const auto& a : activities) d = std::max(d, a.end);
  return d;
}

absl::StatusOr<SessionScript> LoadSessionScript(const fs::path& path) {
  SessionScript s;
  try {
    YAML::Node root = YAML::LoadFile(path.string());
    if (!root.IsMap()) return absl::InvalidArgumentError(path.string() + ": not a YAML mapping");
    if (auto st = CheckKeys(root, {"classroom", "robot", "frames_dir", "enroll", "activities"},
                            path.string());
        !st.ok()) {
      return st;
    }
    const fs::path script_dir = fs::absolute(path).parent_path();
    if (root["classroom"]) s.classroom = root["classroom"].as<std::string>();
    if (root["robot"]) s.robot = root["robot"].as<std::string>();
    s.frames_dir = script_dir;
    if (root["frames_dir"])
      s.frames_dir = Resolve(script_dir, root["frames_dir"].as<std::string>());
    for (const auto& p : root["enroll"]) {
      if (auto st = CheckKeys(p, {"name", "images", "crops"}, "enroll entry"); !st.ok()) return st;
      ScriptPerson person;
      person.name = p["name"].as<std::string>();
      for (const auto& img : p["images"]) {
        person.images.push_back(Resolve(s.frames_dir, img.as<std::string>()));
      }
      if (p["crops"]) person.crops = p["crops"].as<bool>();
      s.enroll.push_back(std::move(person));
    }
    for (const auto& a : root["activities"]) {
      if (auto st = CheckKeys(a, {"name", "kind", "start", "end", "frames"}, "activity");
          !st.ok()) {
        return st;
      }
      ScriptActivity act;
      act.name = a["name"].as<std::string>();
      act.kind = a["kind"].as<std::string>();
      act.start = a["start"].as<double>();
      act.end = a["end"].as<double>();
      for (const auto& f : a["frames"]) {
        if (auto st = CheckKeys(f, {"file", "camera", "at"}, "frame of " + act.name); !st.ok()) {
          return st;
        }
        ScriptFrame frame;
        frame.file = Resolve(s.frames_dir, f["file"].as<std::string>());
        if (f["camera"]) frame.camera = f["camera"].as<std::string>();
        frame.at = f["at"].as<double>();
        act.frames.push_back(std::move(frame));
      }
      s.activities.push_back(std::move(act));
    }
  } catch (const YAML::Exception& e) {
    return absl::InvalidArgumentError(absl::StrCat(path.string(), ": ", e.what()));
  }
  if (auto st = ValidateSessionScript(s); !st.ok()) {
    return absl::Status(st.code(), absl::StrCat(path.string(), ": ", st.message()));
  }
  return s;
}

absl::Status ValidateSessionScript(const SessionScript& s) {
  if (s.classroom.empty() || s.robot.empty()) {
    return absl::InvalidArgumentError("classroom and robot must be non-empty");
  }
  static const std::set<std::string> kKinds = {"song", "game", "give_and_take", "idle"};
  std::vector<const ScriptActivity*> order;
  for (const auto& a : s.activities) {
    if (a.name.empty()) return absl::InvalidArgumentError("an activity has an empty name");
    if (!kKinds.count(a.kind)) {
      return absl::InvalidArgumentError(absl::StrCat("activity '", a.name, "': kind '", a.kind,
                                                     "' is not song, game, give_and_take or idle"));
    }
    if (!(std::isfinite(a.start) && std::isfinite(a.end) && a.start >= 0 && a.start < a.end)) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "activity '%s': need 0 <= start < end, got start %g end %g", a.name, a.start, a.end));
    }
    for (const auto& f : a.frames) {
      if (!(f.at >= 0 && f.at < a.end - a.start)) {
        return absl::InvalidArgumentError(
            absl::StrFormat("activity '%s': frame %s at %g s is outside the activity's %g s",
                            a.name, f.file, f.at, a.end - a.start));
      }
      if (f.camera.empty()) {
        return absl::InvalidArgumentError("activity '" + a.name + "': empty camera id");
      }
      if (!fs::is_regular_file(f.file)) {
        return absl::NotFoundError(
            absl::StrCat("activity '", a.name, "': frame file ", f.file, " does not exist"));
      }
    }
    order.push_back(&a);
  }
  std::sort(order.begin(), order.end(),
            [](const ScriptActivity* x, const ScriptActivity* y) { return x->start < y->start; });
  for (size_t i = 1; i < order.size(); ++i) {
    if (order[i]->start < order[i - 1]->end) {
      return absl::InvalidArgumentError(
          absl::StrFormat("activities '%s' [%g, %g) and '%s' [%g, %g) overlap; one robot runs "
                          "one activity at a time",
                          order[i - 1]->name, order[i - 1]->start, order[i - 1]->end,
                          order[i]->name, order[i]->start, order[i]->end));
    }
  }
  for (const auto& p : s.enroll) {
    if (p.name.empty() || p.images.empty()) {
      return absl::InvalidArgumentError("enroll entry '" + p.name + "' needs a name and images");
    }
    for (const auto& img : p.images) {
      if (!fs::is_regular_file(img)) {
        return absl::NotFoundError(
            absl::StrCat("enroll '", p.name, "': image ", img, " does not exist"));
      }
    }
  }
  return absl::OkStatus();
}

absl::Status WriteSessionScript(const SessionScript& s, const fs::path& path) {
  YAML::Emitter out;
  out << YAML::BeginMap;
  out << YAML::Key << "classroom" << YAML::Value << s.classroom;
  out << YAML::Key << "robot" << YAML::Value << s.robot;
  out << YAML::Key << "frames_dir" << YAML::Value << s.frames_dir.string();
  if (!s.enroll.empty()) {
    out << YAML::Key << "enroll" << YAML::Value << YAML::BeginSeq;
    for (const auto& p : s.enroll) {
      out << YAML::BeginMap << YAML::Key << "name" << YAML::Value << p.name;
      out << YAML::Key << "images" << YAML::Value << YAML::Flow << YAML::BeginSeq;
      for (const auto& img : p.images) out << Relative(s.frames_dir, img);
      out << YAML::EndSeq;
      if (p.crops) out << YAML::Key << "crops" << YAML::Value << true;
      out << YAML::EndMap;
    }
    out << YAML::EndSeq;
  }
  out << YAML::Key << "activities" << YAML::Value << YAML::BeginSeq;
  for (const auto& a : s.activities) {
    out << YAML::BeginMap << YAML::Key << "name" << YAML::Value << a.name;
    out << YAML::Key << "kind" << YAML::Value << a.kind;
    out << YAML::Key << "start" << YAML::Value << a.start;
    out << YAML::Key << "end" << YAML::Value << a.end;
    out << YAML::Key << "frames" << YAML::Value << YAML::BeginSeq;
    for (const auto& f : a.frames) {
      out << YAML::Flow << YAML::BeginMap << YAML::Key << "file" << YAML::Value
          << Relative(s.frames_dir, f.file) << YAML::Key << "camera" << YAML::Value << f.camera
          << YAML::Key << "at" << YAML::Value << f.at << YAML::EndMap;
    }
    out << YAML::EndSeq << YAML::EndMap;
  }
  out << YAML::EndSeq << YAML::EndMap;
  std::ofstream file(path);
  file << out.c_str() << "\n";
  if (!file) return absl::InternalError("cannot write " + path.string());
  return absl::OkStatus();
}

std::vector<TimelineEvent> BuildTimeline(const SessionScript& s) {
  std::vector<TimelineEvent> events;
  for (size_t i = 0; i < s.activities.size(); ++i) {
    const auto& a = s.activities[i];
    events.push_back({TimelineEvent::kStart, a.start, i, 0});
    events.push_back({TimelineEvent::kEnd, a.end, i, 0});
    for (size_t j = 0; j < a.frames.size(); ++j) {
      events.push_back({TimelineEvent::kFrame, a.start + a.frames[j].at, i, j});
    }
  }
  std::stable_sort(events.begin(), events.end(),
                   [](const TimelineEvent& x, const TimelineEvent& y) {
                     if (x.time != y.time) return x.time < y.time;
                     return x.type < y.type;
                   });
  return events;
}

}  // namespace rubi::robot_sim
