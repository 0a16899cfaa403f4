// rubi-loadgen's options (loopback refusal, durations, the YAML scenario),
// its classroom scenes, its /metrics parsing and its error-ratio gate,
// without a server.
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>

#include "loadtest/loadgen.h"
#include "loadtest/loadgen_frames.h"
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
  o.robots.faces_per_frame = 5;
  EXPECT_NE(ValidateOptions(o).message().find("--faces-per-frame 5 is out of range 1..4"),
            std::string::npos);
  o.robots.faces_per_frame = 3;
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
robots: {count: 3, cameras: 3, fps: 2.5, rpc: unary, faces_per_frame: 3}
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
  EXPECT_EQ(o.robots.faces_per_frame, 3);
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

// Single images (two shades, told apart by their mean) become 640x480 scenes: scene-major, the
// same images through a scene, drifting out and back so the last frame is one step from the first.
TEST(LoadgenFrames, ComposeScenesKeepsTheChildrenAndDriftsSmoothly) {
  FrameSet singles;
  for (int i = 0; i < 7; ++i) {
    cv::Mat img(112, 92, CV_8UC3, cv::Scalar::all(20 + 30 * i));
    std::vector<uchar> png;
    ASSERT_TRUE(cv::imencode(".png", img, png));
    singles.encoded.emplace_back(png.begin(), png.end());
  }
  singles.source = "7 test images";
  auto scenes = ComposeScenes(singles, 3, 8, 16);
  ASSERT_TRUE(scenes.ok()) << scenes.status();
  EXPECT_EQ(scenes->scene_frames, 8);
  ASSERT_EQ(scenes->encoded.size(), 2u * 8u);  // 7 images make two scenes of three
  EXPECT_NE(scenes->source.find("2 scenes x 8 frames of 3 faces"), std::string::npos)
      << scenes->source;
  auto decode = [&](size_t i) {
    const std::vector<uchar> b(scenes->encoded[i].begin(), scenes->encoded[i].end());
    return cv::imdecode(b, cv::IMREAD_GRAYSCALE);
  };
  // The first cell's image is 300 wide scaled from 92x112 to 180x220: its top-left pixel moves
  // with the drift (0, 1, 2, 3, 4, 3, 2, 1 px right).
  const int drift[] = {0, 1, 2, 3, 4, 3, 2, 1};
  for (size_t j = 0; j < 8; ++j) {
    cv::Mat f = decode(j);
    ASSERT_EQ(f.size(), cv::Size(640, 480));
    const int x = drift[j];
    EXPECT_NEAR(f.at<uchar>(100, x + 5), 20, 3) << "frame " << j;        // image 0 there
    EXPECT_NEAR(f.at<uchar>(100, 320 + x + 5), 50, 3) << "frame " << j;  // image 1
    EXPECT_NEAR(f.at<uchar>(300, 160 + x + 5), 80, 3) << "frame " << j;  // image 2
  }
  EXPECT_NEAR(decode(8).at<uchar>(100, 5), 110, 3);    // scene 2 starts with image 3
  EXPECT_NEAR(decode(0).at<uchar>(100, 300), 120, 3);  // grey canvas right of the first cell

  EXPECT_EQ(ComposeScenes(singles, 5, 8, 16).status().code(), absl::StatusCode::kInvalidArgument);
  FrameSet two;
  two.encoded = {singles.encoded[0], "not an image"};
  absl::Status s = ComposeScenes(two, 2, 8, 16).status();
  EXPECT_NE(s.message().find("needs at least 2 readable images, the frame set has 1"),
            std::string::npos)
      << s;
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
