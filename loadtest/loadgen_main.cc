// rubi-loadgen: a classroom's mixed traffic against a running rubid, with a
// per-RPC latency report (docs/loadtest.md).
//
//   rubi-loadgen --target 127.0.0.1:50051 --duration 30s [--scenario FILE]
//       [--robots N --fps F] [--episodes M --episode-rate R] [--dashboard-qps Q]
//       [--token-file F] [--tls-ca F ...] [--metrics 127.0.0.1:9464] [--json FILE]
//
// A scenario file sets defaults; flags given on the command line win over it.
// Exit codes: 0 the error ratio is within --max-error-ratio, 1 it is not (or
// nothing was sent), 2 usage, setup or connection error.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include "client/rubi_client.h"
#include "client/tls_flags.h"
#include "loadtest/loadgen.h"
#include "loadtest/loadgen_frames.h"

namespace {

int Fail(const absl::Status& s) {
  std::fprintf(stderr, "rubi-loadgen: %s\n", std::string(s.message()).c_str());
  return 2;
}

// The scenario must be read before the flags are bound, so that flags given
// on the command line overwrite its values (CLI11 leaves an absent option's
// variable alone).
std::string ScenarioArg(int argc, char** argv) {
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--scenario" && i + 1 < argc) return argv[i + 1];
    if (a.rfind("--scenario=", 0) == 0) return a.substr(11);
  }
  return "";
}

}  // namespace

int main(int argc, char** argv) {
  namespace lg = rubi::loadgen;
  lg::Options o;
  const std::string scenario = ScenarioArg(argc, argv);
  if (!scenario.empty()) {
    if (absl::Status s = lg::LoadScenarioFile(scenario, &o); !s.ok()) return Fail(s);
  }
  auto seconds_text = [](std::chrono::nanoseconds d) {
    return std::to_string(std::chrono::duration<double>(d).count()) + "s";
  };
  std::string duration = seconds_text(o.duration), drain = seconds_text(o.drain),
              timeout = seconds_text(o.call_timeout);
  std::string arrivals = o.arrivals == lg::Arrivals::kFixed ? "fixed" : "poisson";
  std::string frames_dir, json_out, token_file, dashboard_token_file, scenario_flag;
  bool synthetic = false;
  int max_frames = 64;
  double max_error_ratio = 0.01;

  CLI::App app("rubi-loadgen: a classroom's mixed traffic against a running rubid");
  app.add_option("--scenario", scenario_flag, "YAML scenario (docs/loadtest.md); flags win");
  app.add_option("--target", o.target, "rubid's gRPC address HOST:PORT");
  app.add_flag("--allow-remote", o.allow_remote,
               "allow a --target/--metrics that is not a loopback address");
  app.add_option("--duration", duration, "traffic window, e.g. 30s (hard cap 10m)");
  app.add_option("--drain", drain, "after the window, how long in-flight calls may take");
  app.add_option("--timeout", timeout, "deadline of each call");
  app.add_option("--arrivals", arrivals, "dashboard arrivals: poisson or fixed")
      ->check(CLI::IsMember({"poisson", "fixed"}));
  app.add_option("--seed", o.seed, "seed of arrivals, beliefs and synthetic frames");
  app.add_option("--classroom", o.classroom, "classroom the frames and dashboard reads use");
  app.add_option("--max-in-flight", o.max_in_flight,
                 "outstanding calls beyond which open-loop arrivals are skipped (and counted)");
  app.add_option("--robots", o.robots.count, "robots sending camera frames");
  app.add_option("--cameras", o.robots.cameras, "cameras per robot, each its own frame stream");
  app.add_option("--fps", o.robots.fps, "frames per second per camera");
  app.add_option("--frames-rpc", o.robots.rpc, "stream (StreamFrames) or unary (AnalyzeFrame)");
  app.add_option("--drop-policy", o.robots.drop_policy, "StreamFrames: drop_oldest or wait");
  app.add_option("--frames-dir", frames_dir,
                 "JPEG/PNG/PGM images to send (default ../shared/data/faces when present)");
  app.add_option("--max-frames", max_frames, "images kept from --frames-dir");
  app.add_flag("--synthetic-frames", synthetic, "draw frames in-process instead of loading them");
  app.add_option("--faces-per-frame", o.robots.faces_per_frame,
                 "2..4: classroom scenes of that many --frames-dir images side by side, the same "
                 "children per camera drifting smoothly (face tracks follow them)");
  app.add_option("--episodes", o.episodes.concurrent, "concurrent AOR episode chains");
  app.add_option("--episode-rate", o.episodes.calls_per_second, "calls per second per chain");
  app.add_option("--model", o.episodes.model, "object model (default: GetModelInfo's first)");
  app.add_option("--arm", o.episodes.arm, "left or right");
  app.add_option("--belief-update", o.episodes.belief_update, "naive_bayes or dirichlet");
  app.add_option("--max-steps", o.episodes.max_steps, "observations per episode (0: rubid's)");
  app.add_option("--dashboard-qps", o.dashboard.qps, "dashboard reads per second");
  app.add_option("--dashboard-rpcs", o.dashboard.rpcs, "reads to rotate through")->delimiter(',');
  app.add_option("--token-file", token_file,
                 "bearer token for every call (an admin credential "
                 "for mixed traffic)");
  app.add_option("--dashboard-token-file", dashboard_token_file,
                 "separate token for the dashboard reads (a teacher credential)");
  rubi::client::TlsFlags tls_flags;
  rubi::client::AddTlsFlags(&app, &tls_flags);
  app.add_option("--metrics", o.metrics_target, "rubid's /metrics HOST:PORT, scraped before/after");
  app.add_option("--json", json_out, "write the report as JSON here");
  app.add_option("--max-error-ratio", max_error_ratio, "exit 1 above this error ratio");
  CLI11_PARSE(app, argc, argv);

  for (auto [text, out, flag] :
       {std::tuple{&duration, &o.duration, "--duration"}, std::tuple{&drain, &o.drain, "--drain"},
        std::tuple{&timeout, &o.call_timeout, "--timeout"}}) {
    auto d = lg::ParseDurationText(*text, flag);
    if (!d.ok()) return Fail(d.status());
    *out = *d;
  }
  o.arrivals = arrivals == "fixed" ? lg::Arrivals::kFixed : lg::Arrivals::kPoisson;
  auto tls = rubi::client::LoadTlsOptions(tls_flags);
  if (!tls.ok()) return Fail(tls.status());
  o.tls = *std::move(tls);
  if (!token_file.empty()) {
    auto token = rubi::client::ReadTokenFile(token_file);
    if (!token.ok()) return Fail(token.status());
    o.token = *token;
  }
  if (!dashboard_token_file.empty()) {
    auto token = rubi::client::ReadTokenFile(dashboard_token_file, "--dashboard-token-file");
    if (!token.ok()) return Fail(token.status());
    o.dashboard_token = *token;
  }

  // Loaded even without robots: setup may enrol a frame as a stand-in person (loadgen.h).
  {
    std::error_code ec;
    if (frames_dir.empty() && !synthetic &&
        std::filesystem::is_directory("../shared/data/faces", ec)) {
      frames_dir = "../shared/data/faces";
    }
    lg::FrameSet frames;
    if (!frames_dir.empty() && !synthetic) {
      auto loaded = lg::LoadFrames(frames_dir, max_frames);
      if (!loaded.ok()) return Fail(loaded.status());
      frames = *std::move(loaded);
    } else {
      frames = lg::SyntheticFrames(8, o.seed);
    }
    if (o.robots.faces_per_frame > 1 && o.robots.faces_per_frame <= 4) {  // else: Run says why
      auto scenes = lg::ComposeScenes(frames, o.robots.faces_per_frame, 32, 16);
      if (!scenes.ok()) return Fail(scenes.status());
      frames = *std::move(scenes);
    }
    o.frames = std::move(frames.encoded);
    o.frames_source = frames.source;
    o.scene_frames = frames.scene_frames;
  }

  auto report = lg::Run(o);
  if (!report.ok()) return Fail(report.status());
  std::fputs(lg::FormatTable(*report, max_error_ratio).c_str(), stdout);
  if (!json_out.empty()) {
    std::ofstream out(json_out);
    out << lg::ToJson(*report, max_error_ratio).dump(2) << "\n";
    if (!out) return Fail(absl::UnavailableError("cannot write --json " + json_out));
  }
  return lg::GatePasses(*report, max_error_ratio) ? 0 : 1;
}
