// rubi-loadgen's engine: a classroom's mixed traffic against a running
// rubid, open loop, bounded in time, with a per-RPC report
// (loadtest/loadgen_report.h). The CLI is loadtest/loadgen_main.cc; the
// tests call Run directly. docs/loadtest.md is the operator's guide.
//
// Traffic (each part off when its count or rate is 0):
//  - robots: `count` robots, each on its own connection with `cameras`
//    cameras (camera ids cam0, cam1, ...), each camera sending frames at
//    `fps` over one StreamFrames stream (re-opened if it breaks) or as
//    AnalyzeFrame calls; frames cycle through Options::frames.
//  - episodes: `concurrent` AOR episode chains, each a call every
//    1 / calls_per_second seconds: StartEpisode, Observe (a belief vector of
//    the model's label count, peaked on a random true label, at the wrist
//    angle the previous answer asked for) until done, EndEpisode, repeat.
//  - dashboard: `qps` reads per second over `rpcs` in turn (GetRubiGram,
//    GetActivityPreferences, GetExpressionTimeline, ListActivities,
//    ListPeople) for the classroom.
// Every arrival time comes from the start time (loadtest/loadgen_schedule.h):
// frames and episode calls at fixed rates, staggered; dashboard reads fixed
// or Poisson. An episode call whose predecessor answered late goes out at
// once, still charged from its scheduled time.
//
// Bounds: traffic is scheduled for `duration` (at most kHardCap); then
// episodes still open are ended and in-flight calls get `drain`; every call's
// deadline is min(send + call_timeout, end of window + drain), so Run returns
// within about duration + drain. Before traffic Run reads GetModelInfo
// (label count, arm) and opens an activity for the classroom (so analytics
// reads find it; ended afterwards); either failing is a note, not an abort,
// so calls refused for credentials are counted as such. Frames write
// sightings into rubid's store: aim it at a test rubid or classroom.
//
// Run refuses (INVALID_ARGUMENT) a target or metrics address off loopback
// unless allow_remote: this tool's traffic is real load.
#ifndef RUBI_LOADTEST_LOADGEN_H_
#define RUBI_LOADTEST_LOADGEN_H_

#include <chrono>
#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "client/rubi_client.h"
#include "loadtest/loadgen_report.h"
#include "loadtest/loadgen_schedule.h"

namespace rubi::loadgen {

inline constexpr std::chrono::minutes kHardCap{10};

struct RobotTraffic {
  int count = 2;
  int cameras = 1;                          // per robot, each its own stream at `fps`
  double fps = 5;                           // per camera
  std::string rpc = "stream";               // stream (StreamFrames) | unary (AnalyzeFrame)
  std::string drop_policy = "drop_oldest";  // drop_oldest | wait (stream only)
  int faces_per_frame = 1;                  // > 1: classroom scenes (ComposeScenes), 2..4
};

struct EpisodeTraffic {
  int concurrent = 4;
  double calls_per_second = 5;                // per episode chain
  std::string model;                          // empty: GetModelInfo's first model
  std::string arm = "left";                   // left | right
  std::string belief_update = "naive_bayes";  // naive_bayes | dirichlet
  uint32_t max_steps = 0;                     // 0: rubid's default
};

struct DashboardTraffic {
  double qps = 1;
  std::vector<std::string> rpcs = {"GetRubiGram", "GetActivityPreferences", "GetExpressionTimeline",
                                   "ListActivities", "ListPeople"};
};

struct Options {
  std::string target = "127.0.0.1:50051";
  bool allow_remote = false;
  std::chrono::nanoseconds duration = std::chrono::seconds(30);
  std::chrono::nanoseconds drain = std::chrono::seconds(5);
  std::chrono::nanoseconds call_timeout = std::chrono::seconds(5);
  Arrivals arrivals = Arrivals::kPoisson;
  uint64_t seed = 1;
  std::string classroom = "loadgen";
  int max_in_flight = 2000;  // per process; later open-loop arrivals are skipped
  RobotTraffic robots;
  EpisodeTraffic episodes;
  DashboardTraffic dashboard;

  // Channel: bearer token (robots and episodes; the dashboard's too unless
  // dashboard_token is set) and TLS, as every rubi client takes them.
  std::string token;
  std::string dashboard_token;
  client::TlsOptions tls;
  int max_message_bytes = 16 * 1024 * 1024;

  std::string metrics_target;       // rubid's /metrics HOST:PORT; empty: not scraped
  std::vector<std::string> frames;  // encoded images; needed when robots.count > 0
  std::string frames_source;
  // > 0: `frames` holds scenes of this many consecutive frames (ComposeScenes); camera c sends
  // scene c % scenes, frame after frame. 0: camera c sends frames c, c + 1, ...
  int scene_frames = 0;
};

// "30s", "500ms", "2m", "1m30s" (absl::ParseDuration) or plain seconds ("30").
absl::StatusOr<std::chrono::nanoseconds> ParseDurationText(const std::string& text,
                                                           const std::string& field);
// 127.0.0.0/8, ::1 or localhost, with a port ("127.0.0.1:50051", "[::1]:50051").
bool IsLoopbackTarget(const std::string& target);
absl::Status ValidateOptions(const Options& options);

// Applies a YAML scenario (docs/loadtest.md) onto `options`; unknown keys are
// an error naming them.
absl::Status ApplyScenarioYaml(const std::string& yaml_text, Options* options);
absl::Status LoadScenarioFile(const std::string& path, Options* options);

absl::StatusOr<Report> Run(const Options& options);

}  // namespace rubi::loadgen

#endif  // RUBI_LOADTEST_LOADGEN_H_
