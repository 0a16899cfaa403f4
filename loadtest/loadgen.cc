// Options of rubi-loadgen: parsing, the YAML scenario, validation. The
// traffic itself is in loadgen_engine.cc.
#include "loadtest/loadgen.h"

#include <arpa/inet.h>
#include <yaml-cpp/yaml.h>

#include <cstring>
#include <fstream>
#include <set>
#include <sstream>

#include "absl/strings/ascii.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/time/time.h"

namespace rubi::loadgen {
namespace {

const std::set<std::string>& DashboardRpcs() {
  static const auto* rpcs =
      new std::set<std::string>{"GetRubiGram", "GetActivityPreferences", "GetExpressionTimeline",
                                "ListActivities", "ListPeople"};
  return *rpcs;
}

// Host part of "host:port" / "[v6]:port"; "" when there is no port.
std::string HostOf(const std::string& target) {
  if (!target.empty() && target.front() == '[') {
    const size_t close = target.find(']');
    if (close == std::string::npos || close + 1 >= target.size() || target[close + 1] != ':') {
      return "";
    }
    return target.substr(1, close - 1);
  }
  const size_t colon = target.rfind(':');
  if (colon == std::string::npos || colon + 1 == target.size()) return "";
  return target.substr(0, colon);
}

// Reads `node[key]` into *out when present; the error names the key.
template <typename T>
absl::Status Get(const YAML::Node& node, const std::string& prefix, const char* key, T* out) {
  const YAML::Node v = node[key];
  if (!v) return absl::OkStatus();
  try {
    *out = v.as<T>();
  } catch (const YAML::Exception& e) {
    return absl::InvalidArgumentError(
        absl::StrCat("scenario key ", prefix, key, ": cannot read '", YAML::Dump(v), "'"));
  }
  return absl::OkStatus();
}

absl::Status CheckKeys(const YAML::Node& node, const std::string& prefix,
                       const std::set<std::string>& known) {
  if (!node.IsMap()) {
    return absl::InvalidArgumentError(
        absl::StrCat("scenario ", prefix.empty() ? "file" : prefix, " must be a mapping of keys"));
  }
  std::vector<std::string> unknown;
  for (const auto& kv : node) {
    const std::string key = kv.first.as<std::string>();
    if (!known.count(key)) unknown.push_back(prefix + key);
  }
  if (unknown.empty()) return absl::OkStatus();
  return absl::InvalidArgumentError(
      absl::StrCat("unknown scenario key(s): ", absl::StrJoin(unknown, ", "),
                   "; known: ", absl::StrJoin(known, ", ")));
}

absl::Status GetDuration(const YAML::Node& node, const char* key, std::chrono::nanoseconds* out) {
  std::string text;
  if (auto s = Get(node, "", key, &text); !s.ok()) return s;
  if (text.empty()) return absl::OkStatus();
  auto d = ParseDurationText(text, absl::StrCat("scenario key ", key));
  if (!d.ok()) return d.status();
  *out = *d;
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<std::chrono::nanoseconds> ParseDurationText(const std::string& text,
                                                           const std::string& field) {
  double seconds = 0;
  absl::Duration d;
  if (absl::SimpleAtod(text, &seconds)) {
    d = absl::Seconds(seconds);
  } else if (!absl::ParseDuration(text, &d)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s = '%s' is not a duration; write e.g. 30s, 500ms, 2m or plain seconds", field, text));
  }
  if (d <= absl::ZeroDuration()) {
    return absl::InvalidArgumentError(absl::StrFormat("%s = '%s' must be positive", field, text));
  }
  return absl::ToChronoNanoseconds(d);
}

bool IsLoopbackTarget(const std::string& target) {
  const std::string host = absl::AsciiStrToLower(HostOf(target));
  if (host == "localhost") return true;
  in_addr v4{};
  if (inet_pton(AF_INET, host.c_str(), &v4) == 1) return (ntohl(v4.s_addr) >> 24) == 127;
  in6_addr v6{};
  if (inet_pton(AF_INET6, host.c_str(), &v6) == 1) {
    static const in6_addr kLoopback = IN6ADDR_LOOPBACK_INIT;
    return std::memcmp(&v6, &kLoopback, sizeof(v6)) == 0;
  }
  return false;
}

absl::Status ValidateOptions(const Options& o) {
  if (HostOf(o.target).empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat("--target '", o.target, "' is not HOST:PORT (e.g. 127.0.0.1:50051)"));
  }
  for (const auto& [flag, addr] :
       {std::pair{"--target", o.target}, std::pair{"--metrics", o.metrics_target}}) {
    if (addr.empty() || o.allow_remote || IsLoopbackTarget(addr)) continue;
    return absl::InvalidArgumentError(absl::StrCat(
        flag, " ", addr,
        " is not a loopback address (127.0.0.0/8, [::1], localhost); rubi-loadgen sends real "
        "load, so aiming it at another machine needs --allow-remote"));
  }
  if (o.duration > kHardCap) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "--duration %.0f s is over the hard cap of %d s; split a longer soak into runs",
        std::chrono::duration<double>(o.duration).count(),
        static_cast<int>(std::chrono::seconds(kHardCap).count())));
  }
  if (o.drain > std::chrono::seconds(60) || o.call_timeout > std::chrono::seconds(60)) {
    return absl::InvalidArgumentError("--drain and --timeout must be at most 60 s");
  }
  const RobotTraffic& r = o.robots;
  if (r.count < 0 || r.count > 256) {
    return absl::InvalidArgumentError(
        absl::StrCat("--robots ", r.count, " is out of range 0..256"));
  }
  if (r.cameras < 1 || r.cameras > 16) {
    return absl::InvalidArgumentError(
        absl::StrCat("--cameras ", r.cameras, " is out of range 1..16"));
  }
  if (r.faces_per_frame < 1 || r.faces_per_frame > 4) {
    return absl::InvalidArgumentError(
        absl::StrCat("--faces-per-frame ", r.faces_per_frame, " is out of range 1..4"));
  }
  if (r.count > 0 && (r.fps <= 0 || r.fps > 120)) {
    return absl::InvalidArgumentError(absl::StrCat("--fps ", r.fps, " is out of range (0, 120]"));
  }
  if (r.rpc != "stream" && r.rpc != "unary") {
    return absl::InvalidArgumentError(
        absl::StrCat("--frames-rpc '", r.rpc, "' must be stream or unary"));
  }
  if (r.drop_policy != "drop_oldest" && r.drop_policy != "wait") {
    return absl::InvalidArgumentError(
        absl::StrCat("--drop-policy '", r.drop_policy, "' must be drop_oldest or wait"));
  }
  if (r.count > 0 && o.frames.empty()) {
    return absl::InvalidArgumentError("robots send frames, but no frame is loaded");
  }
  const EpisodeTraffic& e = o.episodes;
  if (e.concurrent < 0 || e.concurrent > 5000) {
    return absl::InvalidArgumentError(
        absl::StrCat("--episodes ", e.concurrent, " is out of range 0..5000"));
  }
  if (e.concurrent > 0 && (e.calls_per_second <= 0 || e.calls_per_second > 1000)) {
    return absl::InvalidArgumentError(
        absl::StrCat("--episode-rate ", e.calls_per_second, " is out of range (0, 1000]"));
  }
  if (e.arm != "left" && e.arm != "right") {
    return absl::InvalidArgumentError(absl::StrCat("--arm '", e.arm, "' must be left or right"));
  }
  if (e.belief_update != "naive_bayes" && e.belief_update != "dirichlet") {
    return absl::InvalidArgumentError(
        absl::StrCat("--belief-update '", e.belief_update, "' must be naive_bayes or dirichlet"));
  }
  const DashboardTraffic& d = o.dashboard;
  if (d.qps < 0 || d.qps > 10000) {
    return absl::InvalidArgumentError(
        absl::StrCat("--dashboard-qps ", d.qps, " is out of range 0..10000"));
  }
  if (d.qps > 0 && d.rpcs.empty()) {
    return absl::InvalidArgumentError("--dashboard-rpcs is empty but --dashboard-qps > 0");
  }
  for (const auto& rpc : d.rpcs) {
    if (!DashboardRpcs().count(rpc)) {
      return absl::InvalidArgumentError(absl::StrCat("--dashboard-rpcs: '", rpc, "' is not one of ",
                                                     absl::StrJoin(DashboardRpcs(), ", ")));
    }
  }
  if (r.count == 0 && e.concurrent == 0 && d.qps == 0) {
    return absl::InvalidArgumentError(
        "no traffic: --robots, --episodes and --dashboard-qps are all 0");
  }
  if (o.max_in_flight < 1) return absl::InvalidArgumentError("--max-in-flight must be >= 1");
  if (o.classroom.empty()) return absl::InvalidArgumentError("--classroom is empty");
  return absl::OkStatus();
}

absl::Status ApplyScenarioYaml(const std::string& yaml_text, Options* o) {
  YAML::Node root;
  try {
    root = YAML::Load(yaml_text);
  } catch (const YAML::Exception& e) {
    return absl::InvalidArgumentError(absl::StrCat("scenario is not YAML: ", e.what()));
  }
  if (root.IsNull()) return absl::OkStatus();
  if (auto s = CheckKeys(root, "",
                         {"target", "duration", "drain", "timeout", "arrivals", "seed", "classroom",
                          "max_in_flight", "robots", "episodes", "dashboard"});
      !s.ok()) {
    return s;
  }
  absl::Status s;
  auto all = [&s](std::initializer_list<absl::Status> list) {
    for (const auto& one : list) {
      if (s.ok() && !one.ok()) s = one;
    }
  };
  std::string arrivals;
  all({Get(root, "", "target", &o->target), GetDuration(root, "duration", &o->duration),
       GetDuration(root, "drain", &o->drain), GetDuration(root, "timeout", &o->call_timeout),
       Get(root, "", "arrivals", &arrivals), Get(root, "", "seed", &o->seed),
       Get(root, "", "classroom", &o->classroom),
       Get(root, "", "max_in_flight", &o->max_in_flight)});
  if (!s.ok()) return s;
  if (arrivals == "fixed") o->arrivals = Arrivals::kFixed;
  if (arrivals == "poisson") o->arrivals = Arrivals::kPoisson;
  if (!arrivals.empty() && arrivals != "fixed" && arrivals != "poisson") {
    return absl::InvalidArgumentError(
        absl::StrCat("scenario key arrivals: '", arrivals, "' must be fixed or poisson"));
  }
  if (const YAML::Node n = root["robots"]) {
    if (s = CheckKeys(n, "robots.",
                      {"count", "cameras", "fps", "rpc", "drop_policy", "faces_per_frame"});
        !s.ok())
      return s;
    all({Get(n, "robots.", "count", &o->robots.count),
         Get(n, "robots.", "cameras", &o->robots.cameras), Get(n, "robots.", "fps", &o->robots.fps),
         Get(n, "robots.", "rpc", &o->robots.rpc),
         Get(n, "robots.", "drop_policy", &o->robots.drop_policy),
         Get(n, "robots.", "faces_per_frame", &o->robots.faces_per_frame)});
  }
  if (const YAML::Node n = root["episodes"]) {
    if (s = CheckKeys(
            n, "episodes.",
            {"concurrent", "calls_per_second", "model", "arm", "belief_update", "max_steps"});
        !s.ok()) {
      return s;
    }
    all({Get(n, "episodes.", "concurrent", &o->episodes.concurrent),
         Get(n, "episodes.", "calls_per_second", &o->episodes.calls_per_second),
         Get(n, "episodes.", "model", &o->episodes.model),
         Get(n, "episodes.", "arm", &o->episodes.arm),
         Get(n, "episodes.", "belief_update", &o->episodes.belief_update),
         Get(n, "episodes.", "max_steps", &o->episodes.max_steps)});
  }
  if (const YAML::Node n = root["dashboard"]) {
    if (s = CheckKeys(n, "dashboard.", {"qps", "rpcs"}); !s.ok()) return s;
    all({Get(n, "dashboard.", "qps", &o->dashboard.qps),
         Get(n, "dashboard.", "rpcs", &o->dashboard.rpcs)});
  }
  return s;
}

absl::Status LoadScenarioFile(const std::string& path, Options* options) {
  std::ifstream in(path);
  if (!in) return absl::NotFoundError(absl::StrCat("cannot read --scenario ", path));
  std::stringstream text;
  text << in.rdbuf();
  absl::Status s = ApplyScenarioYaml(text.str(), options);
  if (!s.ok()) return absl::Status(s.code(), absl::StrCat(path, ": ", s.message()));
  return s;
}

}  // namespace rubi::loadgen
