// rubid as a real process: port files, health, /metrics, message-size limit,
// idle expiry in real time, startup errors, and graceful SIGTERM.
#include <chrono>
#include <thread>

#include "client/rubi_client.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/server/rubid_test_util.h"

namespace rubi::testing {
namespace {

using ::testing::HasSubstr;

class RubidTest : public ::testing::Test {
 protected:
  void SetUp() override { models_ = MakeTempDir("rubid_models_"); }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(models_, ec);
  }
  fs::path models_;
};

TEST_F(RubidTest, ServesHealthMetricsAndEpisodesThenExitsCleanlyOnSigterm) {
  fs::path model = WriteTestModel(models_);
  RubidProcess rubid;
  ASSERT_NO_FATAL_FAILURE(rubid.Start(
      {"--model-dir", model.string(), "--idle-timeout", "1", "--max-message-bytes", "4096"}));

  client::ClientOptions options;
  options.target = "127.0.0.1:" + std::to_string(rubid.port());
  client::RubiClient client(options);
  auto health = client.Health();
  ASSERT_TRUE(health.ok()) << health.status();
  EXPECT_EQ(*health, client::HealthStatus::kServing);
  auto service_health = client.Health("rubi.v1.ActiveRecognition");
  ASSERT_TRUE(service_health.ok()) << service_health.status();
  EXPECT_EQ(*service_health, client::HealthStatus::kServing);

  auto stub = MakeStub(rubid.port());
  v1::StartEpisodeRequest start;
  start.set_arm(v1::ARM_LEFT);
  start.set_model("test");
  v1::StartEpisodeResponse started;
  {
    grpc::ClientContext ctx;
    SetDeadline(&ctx);
    ASSERT_TRUE(stub->StartEpisode(&ctx, start, &started).ok());
  }
  EXPECT_DOUBLE_EQ(started.idle_timeout_seconds(), 1.0);

  // A belief bigger than --max-message-bytes is refused by gRPC itself.
  {
    v1::ObserveRequest big;
    big.set_episode_id(started.episode_id());
    for (int i = 0; i < 2000; ++i) big.mutable_belief()->add_probabilities(1.0f);
    v1::ObserveResponse resp;
    grpc::ClientContext ctx;
    SetDeadline(&ctx);
    grpc::Status s = stub->Observe(&ctx, big, &resp);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << s.error_message();
  }

  // Idle for 2.5 s with a 1 s timeout: the reaper (or the lookup) expires it.
  std::this_thread::sleep_for(std::chrono::milliseconds(2500));
  {
    v1::ObserveRequest req;
    req.set_episode_id(started.episode_id());
    req.set_wrist_angle(1.0);
    for (int i = 0; i < 3; ++i) req.mutable_belief()->add_probabilities(1.0f);
    v1::ObserveResponse resp;
    grpc::ClientContext ctx;
    SetDeadline(&ctx);
    grpc::Status s = stub->Observe(&ctx, req, &resp);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND);
    EXPECT_THAT(s.error_message(), ::testing::MatchesRegex("episode ep_[0-9a-f]{32} expired at "
                                                           "20[0-9-]+T[0-9:.]+Z after 1 s idle"));
  }

  std::string metrics = HttpGet(rubid.metrics_port(), "/metrics");
  EXPECT_THAT(metrics, HasSubstr("200 OK"));
  EXPECT_THAT(metrics, HasSubstr("rubi_episodes_started_total 1"));
  EXPECT_THAT(metrics, HasSubstr("rubi_episodes_ended_total{reason=\"expired\"} 1"));
  EXPECT_THAT(metrics, HasSubstr("rubi_episodes_active 0"));
  EXPECT_THAT(metrics, HasSubstr("rubi_models_loaded 1"));
  EXPECT_THAT(metrics,
              HasSubstr("rubi_rpc_requests_total{code=\"NOT_FOUND\",method=\"Observe\"} 1"));
  EXPECT_THAT(metrics, HasSubstr("rubi_rpc_duration_seconds_bucket{method=\"StartEpisode\""));

  auto t0 = std::chrono::steady_clock::now();
  rubid.Signal(SIGTERM);
  auto status = rubid.WaitExit(std::chrono::seconds(8));
  ASSERT_TRUE(status.has_value()) << "rubid did not exit within 8 s of SIGTERM";
  EXPECT_LT(std::chrono::steady_clock::now() - t0, std::chrono::seconds(5));
  ASSERT_TRUE(WIFEXITED(*status));
  EXPECT_EQ(WEXITSTATUS(*status), 0) << rubid.Stderr();
  EXPECT_THAT(rubid.Stderr(), HasSubstr("shutting down"));
}

TEST_F(RubidTest, MissingModelDirectoryIsAStartupError) {
  RubidProcess rubid;
  rubid.Spawn({"--listen", "127.0.0.1:0", "--metrics-listen", "", "--store",
               ":memory:", "--model-dir", (models_ / "does_not_exist").string()});
  auto status = rubid.WaitExit(std::chrono::seconds(10));
  ASSERT_TRUE(status.has_value());
  ASSERT_TRUE(WIFEXITED(*status));
  EXPECT_EQ(WEXITSTATUS(*status), 1);
  EXPECT_THAT(rubid.Stderr(), HasSubstr("rubid failed to start"));
  EXPECT_THAT(rubid.Stderr(), HasSubstr("does_not_exist"));
}

TEST_F(RubidTest, UnknownConfigKeyIsAStartupError) {
  fs::path model = WriteTestModel(models_);
  fs::path config = models_ / "rubid.yaml";
  std::ofstream(config) << "listen: 127.0.0.1:0\nmodels: [" << model.string()
                        << "]\nepisodes:\n  idle_timout_seconds: 5\nverbose: true\n";
  RubidProcess rubid;
  rubid.Spawn({"--config", config.string(), "--metrics-listen", ""});
  auto status = rubid.WaitExit(std::chrono::seconds(10));
  ASSERT_TRUE(status.has_value());
  EXPECT_EQ(WEXITSTATUS(*status), 1);
  EXPECT_THAT(rubid.Stderr(),
              HasSubstr("unknown configuration key(s): verbose, episodes.idle_timout_seconds"));
}

TEST_F(RubidTest, BusyPortIsAStartupError) {
  fs::path model = WriteTestModel(models_);
  RubidProcess first;
  ASSERT_NO_FATAL_FAILURE(first.Start({"--model-dir", model.string()}));
  RubidProcess second;
  second.Spawn({"--listen", "127.0.0.1:" + std::to_string(first.port()), "--metrics-listen", "",
                "--store", ":memory:", "--model-dir", model.string()});
  auto status = second.WaitExit(std::chrono::seconds(10));
  ASSERT_TRUE(status.has_value());
  EXPECT_EQ(WEXITSTATUS(*status), 1);
  EXPECT_THAT(second.Stderr(), HasSubstr("cannot listen for gRPC on 127.0.0.1:"));
}

TEST_F(RubidTest, HelpExitsZero) {
  RubidProcess rubid;
  rubid.Spawn({"--help"});
  auto status = rubid.WaitExit(std::chrono::seconds(10));
  ASSERT_TRUE(status.has_value());
  EXPECT_EQ(WEXITSTATUS(*status), 0);
  EXPECT_THAT(rubid.Stderr(), HasSubstr("--max-message-bytes"));
}

// Object models are optional: without any, rubid serves the rest and
// ActiveRecognition says how to add one; models under --models-dir are
// picked up without --model-dir.
TEST_F(RubidTest, StartsWithoutObjectModelsAndPicksUpTheModelsFolder) {
  RubidProcess bare;
  ASSERT_NO_FATAL_FAILURE(bare.Start({"--models-dir", (models_ / "empty").string()}));
  EXPECT_THAT(bare.Stderr(), HasSubstr("no object models"));
  client::ClientOptions o;
  o.target = "127.0.0.1:" + std::to_string(bare.port());
  client::RubiClient c(o);
  v1::StartEpisodeRequest req;
  req.set_arm(v1::ARM_RIGHT);
  req.set_model("test");
  auto started = c.StartEpisode(req);
  EXPECT_EQ(started.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(started.status().message(), HasSubstr("no object models are loaded"));
  EXPECT_THAT(started.status().message(), HasSubstr("--model-dir"));
  auto health = c.Health("");
  ASSERT_TRUE(health.ok()) << health.status();

  WriteTestModel(models_ / "found");
  RubidProcess found;
  ASSERT_NO_FATAL_FAILURE(found.Start({"--models-dir", (models_ / "found").string()}));
  client::ClientOptions f;
  f.target = "127.0.0.1:" + std::to_string(found.port());
  client::RubiClient fc(f);
  auto ok = fc.StartEpisode(req);
  EXPECT_TRUE(ok.ok()) << ok.status();
}

}  // namespace
}  // namespace rubi::testing
