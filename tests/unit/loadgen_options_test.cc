// rubi-loadgen's options (loopback refusal, durations, the YAML scenario),
// its /metrics parsing and its error-ratio gate, without a server.
#include <gtest/gtest.h>

#include "loadtest/loadgen.h"
#include "loadtest/loadgen_report.h"

namespace rubi::loadgen {
namespace {

Options Valid() {
  Options o;
  o.robots.count = 0;  // no frames needed
  return o;
}

TEST(LoadgenOptions, OnlyLoopbackTargetsWithoutAllowRemote) {
  for (const char* t :
       {"127.0.0.1:50051", "127.8.9.10:1", "localhost:50051", "LOCALHOST:1", "[::1]:50051"}) {
    EXPECT_TRUE(IsLoopbackTarget(t)) << t;
  }
  for (const char* t : {"10.0.0.5:50051", "192.168.1.2:50051", "0.0.0.0:50051", "[::]:50051",
                        "rubi.school.lan:50051", "128.0.0.1:50051", "127.0.0.1", "[::1]"}) {
    EXPECT_FALSE(IsLoopbackTarget(t)) << t;
  }
  Options o = Valid();
  o.target = "10.0.0.5:50051";
  absl::Status s = ValidateOptions(o);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("--allow-remote"), std::string::npos) << s;
  o.allow_remote = true;
  EXPECT_TRUE(ValidateOptions(o).ok());
  o = Valid();
  o.metrics_target = "10.0.0.5:9464";
  EXPECT_EQ(ValidateOptions(o).code(), absl::StatusCode::kInvalidArgument);
}

TEST(LoadgenOptions, DurationsAndTheHardCap) {
  EXPECT_EQ(*ParseDurationText("30s", "--duration"), std::chrono::seconds(30));
  EXPECT_EQ(*ParseDurationText("1m30s", "--duration"), std::chrono::seconds(90));
  EXPECT_EQ(*ParseDurationText("250ms", "--duration"), std::chrono::milliseconds(250));
  EXPECT_EQ(*ParseDurationText("2.5", "--duration"), std::chrono::milliseconds(2500));
  EXPECT_EQ(ParseDurationText("soon", "--duration").status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(ParseDurationText("-1s", "--duration").status().code(),
            absl::StatusCode::kInvalidArgument);
  Options o = Valid();
  o.duration = std::chrono::minutes(10);
  EXPECT_TRUE(ValidateOptions(o).ok());
  o.duration = std::chrono::minutes(10) + std::chrono::seconds(1);
  absl::Status s = ValidateOptions(o);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("hard cap of 600 s"), std::string::npos) << s;
}

TEST(LoadgenOptions, RefusesNoTrafficAndFramelessRobots) {
  Options o = Valid();
  o.episodes.concurrent = 0;
  o.dashboard.qps = 0;
  EXPECT_NE(ValidateOptions(o).message().find("no traffic"), std::string::npos);
  o = Valid();
  o.robots.count = 2;
  EXPECT_NE(ValidateOptions(o).message().find("no frame is loaded"), std::string::npos);
  o.frames = {"x"};
  EXPECT_TRUE(ValidateOptions(o).ok());
  o.robots.cameras = 0;
  EXPECT_NE(ValidateOptions(o).message().find("--cameras 0"), std::string::npos);
  o.robots.cameras = 17;
  EXPECT_NE(ValidateOptions(o).message().find("1..16"), std::string::npos);
  o.robots.cameras = 3;
  EXPECT_TRUE(ValidateOptions(o).ok());
  o.dashboard.rpcs = {"GetRubiGram", "DropTables"};
  EXPECT_NE(ValidateOptions(o).message().find("'DropTables'"), std::string::npos);
}

TEST(LoadgenOptions, ScenarioYamlSetsEveryPart) {
  Options o;
  ASSERT_TRUE(ApplyScenarioYaml(R"(
duration: 45s
arrivals: fixed
seed: 9
classroom: room-2
robots: {count: 3, cameras: 3, fps: 2.5, rpc: unary}
episodes: {concurrent: 6, calls_per_second: 8, model: coil, arm: right, max_steps: 4}
dashboard: {qps: 0.5, rpcs: [GetRubiGram, ListPeople]}
)",
                                &o)
                  .ok());
  EXPECT_EQ(o.duration, std::chrono::seconds(45));
  EXPECT_EQ(o.arrivals, Arrivals::kFixed);
  EXPECT_EQ(o.seed, 9u);
  EXPECT_EQ(o.classroom, "room-2");
  EXPECT_EQ(o.robots.count, 3);
  EXPECT_EQ(o.robots.cameras, 3);
  EXPECT_DOUBLE_EQ(o.robots.fps, 2.5);
  EXPECT_EQ(o.robots.rpc, "unary");
  EXPECT_EQ(o.robots.drop_policy, "drop_oldest");  // untouched default
  EXPECT_EQ(o.episodes.concurrent, 6);
  EXPECT_DOUBLE_EQ(o.episodes.calls_per_second, 8);
  EXPECT_EQ(o.episodes.model, "coil");
  EXPECT_EQ(o.episodes.arm, "right");
  EXPECT_EQ(o.episodes.max_steps, 4u);
  EXPECT_DOUBLE_EQ(o.dashboard.qps, 0.5);
  EXPECT_EQ(o.dashboard.rpcs, (std::vector<std::string>{"GetRubiGram", "ListPeople"}));
}

TEST(LoadgenOptions, ScenarioTyposAreErrorsNamingTheKey) {
  Options o;
  absl::Status s = ApplyScenarioYaml("robots: {count: 2, fsp: 5}\n", &o);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("robots.fsp"), std::string::npos) << s;
  s = ApplyScenarioYaml("episodes: {concurrent: many}\n", &o);
  EXPECT_NE(s.message().find("episodes.concurrent"), std::string::npos) << s;
  s = ApplyScenarioYaml("duration: forever\n", &o);
  EXPECT_NE(s.message().find("'forever' is not a duration"), std::string::npos) << s;
}

TEST(LoadgenReport, MetricsDeltasAndMeanHandlerTime) {
  const auto before = ParseMetricsText(
      "# HELP rubi_rpc_requests_total Finished RPCs\n"
      "rubi_rpc_requests_total{code=\"OK\",method=\"Observe\"} 10\n"
      "rubi_rpc_duration_seconds_sum{method=\"Observe\"} 0.5\n"
      "rubi_rpc_duration_seconds_count{method=\"Observe\"} 10\n");
  EXPECT_DOUBLE_EQ(before.at("rubi_rpc_requests_total{code=\"OK\",method=\"Observe\"}"), 10);
  const auto after = ParseMetricsText(
      "rubi_rpc_requests_total{code=\"OK\",method=\"Observe\"} 110\n"
      "rubi_rpc_requests_total{code=\"UNAUTHENTICATED\",method=\"GetModelInfo\"} 3 1700000000\n"
      "rubi_rpc_duration_seconds_sum{method=\"Observe\"} 0.7\n"
      "rubi_rpc_duration_seconds_count{method=\"Observe\"} 110\n"
      "rubi_auth_denied_total{reason=\"unknown_token\"} 3\n");
  ServerView view;
  DiffMetrics(before, after, &view);
  EXPECT_TRUE(view.scraped);
  EXPECT_DOUBLE_EQ(view.requests["Observe"]["OK"], 100);
  EXPECT_DOUBLE_EQ(view.requests["GetModelInfo"]["UNAUTHENTICATED"], 3);
  EXPECT_NEAR(view.mean_handler_ms["Observe"], 2.0, 1e-9);  // 0.2 s over 100 calls
  EXPECT_DOUBLE_EQ(view.counters["rubi_auth_denied_total{reason=\"unknown_token\"}"], 3);
}

TEST(LoadgenReport, GateCountsErrorsAndSkipsOverAttempts) {
  Report r;
  EXPECT_FALSE(GatePasses(r, 0.01));  // nothing sent proves nothing
  KindStats a;
  a.kind = "Observe";
  a.sent = 990;
  a.ok = 985;
  a.errors["DEADLINE_EXCEEDED"] = 5;
  a.skipped = 10;
  r.kinds.push_back(a);
  // (5 errors + 10 skipped) / (990 sent + 10 skipped) = 0.015
  EXPECT_DOUBLE_EQ(r.ErrorRatio(), 0.015);
  EXPECT_FALSE(GatePasses(r, 0.01));
  EXPECT_TRUE(GatePasses(r, 0.015));
  const auto j = ToJson(r, 0.01);
  EXPECT_EQ(j["totals"]["errors"], 15);
  EXPECT_EQ(j["kinds"][0]["errors"]["DEADLINE_EXCEEDED"], 5);
  EXPECT_EQ(j["gate"]["passed"], false);
}

}  // namespace
}  // namespace rubi::loadgen
