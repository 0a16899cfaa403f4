// The ActiveRecognition service in-process (RubidServer on 127.0.0.1:0 with a
// FakeClock), driven through generated stubs: whole episodes (unary and
// streaming) and every bad input with its exact gRPC code and message.
#include <cmath>
#include <limits>
#include <string>
#include <thread>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "server/rubid_server.h"
#include "tests/server/rubid_test_util.h"

namespace rubi::server {
namespace {

using ::rubi::testing::MakeStub;
using ::rubi::testing::SetDeadline;
using ::testing::HasSubstr;

class ServiceTest : public ::testing::Test {
 protected:
  void StartServer(int64_t max_episodes = 100) {
    Config config;
    config.listen = "127.0.0.1:0";
    config.store_path = ":memory:";
    config.metrics_listen = "";  // Scrape() reads the registry directly
    config.max_episodes = max_episodes;
    config.shutdown_grace_seconds = 0.5;
    aor::testing::TestModelSpec spec;  // 3 labels, relative actions, range [0, pi]
    auto models = ModelRegistry::FromModels({aor::testing::MakeSharedTestModel(spec)});
    ASSERT_TRUE(models.ok());
    auto server = RubidServer::Start(config, *std::move(models), &clock_);
    ASSERT_TRUE(server.ok()) << server.status();
    server_ = *std::move(server);
    stub_ = MakeStub(server_->port());
  }
  void SetUp() override { StartServer(); }

  v1::StartEpisodeRequest StartRequest(uint32_t max_steps = 3) {
    v1::StartEpisodeRequest req;
    req.set_arm(v1::ARM_RIGHT);
    req.set_model("test");
    req.set_policy("sequential");
    req.set_max_steps(max_steps);
    req.set_seed(7);
    return req;
  }

  grpc::Status Start(const v1::StartEpisodeRequest& req, v1::StartEpisodeResponse* resp) {
    grpc::ClientContext ctx;
    SetDeadline(&ctx);
    return stub_->StartEpisode(&ctx, req, resp);
  }
  std::string StartOk(uint32_t max_steps = 3) {
    v1::StartEpisodeResponse resp;
    grpc::Status s = Start(StartRequest(max_steps), &resp);
    EXPECT_TRUE(s.ok()) << s.error_message();
    return resp.episode_id();
  }

  grpc::Status Observe(const std::string& id, std::vector<float> belief, double angle,
                       v1::ObserveResponse* resp, uint32_t step = 0, bool posterior = false) {
    v1::ObserveRequest req;
    req.set_episode_id(id);
    req.set_wrist_angle(angle);
    for (float p : belief) req.mutable_belief()->add_probabilities(p);
    req.set_step(step);
    req.set_include_posterior(posterior);
    grpc::ClientContext ctx;
    SetDeadline(&ctx);
    return stub_->Observe(&ctx, req, resp);
  }

  void ExpectObserveError(const std::string& id, std::vector<float> belief, double angle,
                          grpc::StatusCode code, const std::string& substring) {
    v1::ObserveResponse resp;
    grpc::Status s = Observe(id, std::move(belief), angle, &resp);
    EXPECT_EQ(s.error_code(), code) << s.error_message();
    EXPECT_THAT(s.error_message(), HasSubstr(substring));
  }

  FakeClock clock_;
  std::unique_ptr<RubidServer> server_;
  std::unique_ptr<v1::ActiveRecognition::Stub> stub_;
};

TEST_F(ServiceTest, UnaryWholeEpisode) {
  v1::StartEpisodeResponse started;
  ASSERT_TRUE(Start(StartRequest(3), &started).ok());
  EXPECT_THAT(started.episode_id(), ::testing::MatchesRegex("ep_[0-9a-f]{32}"));
  EXPECT_EQ(started.num_labels(), 3u);
  EXPECT_EQ(started.policy(), "sequential");
  EXPECT_EQ(started.belief_update(), v1::BELIEF_UPDATE_NAIVE_BAYES);
  EXPECT_EQ(started.max_steps(), 3u);
  EXPECT_DOUBLE_EQ(started.max_angle(), M_PI);
  EXPECT_DOUBLE_EQ(started.idle_timeout_seconds(), 60.0);
  const std::string id = started.episode_id();

  // Three views of [0.1, 0.8, 0.1]: naive Bayes gives 0.8^t / (0.8^t + 2 * 0.1^t).
  double angle = 1.0;
  for (uint32_t step = 1; step <= 3; ++step) {
    v1::ObserveResponse r;
    ASSERT_TRUE(Observe(id, {0.1f, 0.8f, 0.1f}, angle, &r, step, true).ok());
    const double p1 = std::pow(0.8, step), p0 = std::pow(0.1, step);
    const double expected = p1 / (p1 + 2 * p0);
    EXPECT_EQ(r.step(), step);
    EXPECT_EQ(r.predicted_label_index(), 1u);
    EXPECT_EQ(r.predicted_label(), "obj1");
    EXPECT_NEAR(r.confidence(), expected, 1e-5);
    ASSERT_EQ(r.top_size(), 3);  // top_k 0 -> 5, capped at 3 labels
    EXPECT_EQ(r.top(0).label_index(), 1u);
    EXPECT_EQ(r.top(1).label_index(), 0u);  // tie broken by index
    EXPECT_NEAR(r.top(1).probability(), p0 / (p1 + 2 * p0), 1e-6);
    ASSERT_EQ(r.posterior_size(), 3);
    EXPECT_NEAR(r.posterior(1), expected, 1e-5);
    if (step < 3) {
      EXPECT_FALSE(r.done());
      ASSERT_TRUE(r.has_next_action());
      EXPECT_GE(r.next_action().target_angle(), 0.0);
      EXPECT_LE(r.next_action().target_angle(), M_PI);
      EXPECT_NEAR(r.next_action().offset(), r.next_action().target_angle() - angle, 1e-9);
      angle = r.next_action().target_angle();
    } else {
      EXPECT_TRUE(r.done());
      EXPECT_EQ(r.done_reason(), v1::DONE_REASON_BUDGET);
      EXPECT_FALSE(r.has_next_action());
    }
  }

  ExpectObserveError(id, {0.1f, 0.8f, 0.1f}, angle, grpc::StatusCode::FAILED_PRECONDITION,
                     "episode finished after 3 observations");

  clock_.Advance(absl::Milliseconds(2500));
  v1::EndEpisodeRequest end;
  end.set_episode_id(id);
  v1::EndEpisodeResponse ended;
  grpc::ClientContext ctx;
  ASSERT_TRUE(stub_->EndEpisode(&ctx, end, &ended).ok());
  EXPECT_EQ(ended.summary().steps(), 3u);
  EXPECT_EQ(ended.summary().visited_angles_size(), 3);
  EXPECT_DOUBLE_EQ(ended.summary().visited_angles(0), 1.0);
  EXPECT_EQ(ended.summary().actions_size(), 2);
  EXPECT_EQ(ended.summary().final_label(), "obj1");
  EXPECT_TRUE(ended.summary().done());
  EXPECT_EQ(ended.summary().done_reason(), v1::DONE_REASON_BUDGET);
  EXPECT_DOUBLE_EQ(ended.summary().duration_seconds(), 2.5);

  // Ended: NOT_FOUND for both Observe and a second EndEpisode.
  ExpectObserveError(id, {0.1f, 0.8f, 0.1f}, angle, grpc::StatusCode::NOT_FOUND,
                     "was ended at 2026-01-01T00:00:02.500Z");
  grpc::ClientContext ctx2;
  EXPECT_EQ(stub_->EndEpisode(&ctx2, end, &ended).error_code(), grpc::StatusCode::NOT_FOUND);

  std::string metrics = server_->metrics().Scrape();
  EXPECT_THAT(metrics, HasSubstr("rubi_observations_total{belief_update=\"naive_bayes\"} 3"));
  EXPECT_THAT(metrics, HasSubstr("rubi_episodes_ended_total{reason=\"ended\"} 1"));
  EXPECT_THAT(metrics, HasSubstr("rubi_episodes_active 0"));
  EXPECT_THAT(metrics, HasSubstr("rubi_rpc_requests_total{code=\"OK\",method=\"Observe\"} 3"));
  EXPECT_THAT(metrics,
              HasSubstr("rubi_rpc_requests_total{code=\"NOT_FOUND\",method=\"EndEpisode\"} 1"));
  EXPECT_THAT(metrics, HasSubstr("rubi_models_loaded 1"));
}

TEST_F(ServiceTest, UnnormalisedBeliefIsNormalised) {
  std::string id = StartOk();
  v1::ObserveResponse r;
  ASSERT_TRUE(Observe(id, {2.0f, 16.0f, 2.0f}, 1.0, &r, 0, true).ok());
  ASSERT_EQ(r.posterior_size(), 3);
  EXPECT_NEAR(r.posterior(0), 0.1, 1e-6);
  EXPECT_NEAR(r.posterior(1), 0.8, 1e-6);
  EXPECT_NEAR(r.posterior(2), 0.1, 1e-6);
  EXPECT_NEAR(r.confidence(), 0.8, 1e-6);
}

TEST_F(ServiceTest, TopKIsRespected) {
  std::string id = StartOk();
  v1::ObserveRequest req;
  req.set_episode_id(id);
  req.set_wrist_angle(1.0);
  for (float p : {0.2f, 0.3f, 0.5f}) req.mutable_belief()->add_probabilities(p);
  req.set_top_k(2);
  v1::ObserveResponse r;
  grpc::ClientContext ctx;
  ASSERT_TRUE(stub_->Observe(&ctx, req, &r).ok());
  ASSERT_EQ(r.top_size(), 2);
  EXPECT_EQ(r.top(0).label(), "obj2");
  EXPECT_NEAR(r.top(0).probability(), 0.5, 1e-6);
  EXPECT_EQ(r.top(1).label(), "obj1");
  EXPECT_EQ(r.posterior_size(), 0);
}

TEST_F(ServiceTest, BadBeliefs) {
  std::string id = StartOk();
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  using C = grpc::StatusCode;
  ExpectObserveError(id, {0.5f, 0.5f}, 1.0, C::INVALID_ARGUMENT,
                     "belief has 2 entries but model has 3 labels");
  ExpectObserveError(id, {0.5f, nan, 0.5f}, 1.0, C::INVALID_ARGUMENT, "belief[1] is NaN");
  ExpectObserveError(id, {inf, 0.5f, 0.5f}, 1.0, C::INVALID_ARGUMENT, "belief[0] is +Inf");
  ExpectObserveError(id, {0.5f, 0.5f, -0.1f}, 1.0, C::INVALID_ARGUMENT,
                     "belief[2] = -0.1 is negative");
  ExpectObserveError(id, {0.0f, 0.0f, 0.0f}, 1.0, C::INVALID_ARGUMENT, "belief sums to 0");
  ExpectObserveError(id, {0.2f, 0.3f, 0.5f}, 4.0, C::INVALID_ARGUMENT,
                     "wrist_angle = 4 is outside the right arm's range");
  ExpectObserveError(id, {0.2f, 0.3f, 0.5f}, std::nan(""), C::INVALID_ARGUMENT,
                     "is outside the right arm's range");
  // No observation at all.
  v1::ObserveRequest req;
  req.set_episode_id(id);
  v1::ObserveResponse resp;
  grpc::ClientContext ctx;
  grpc::Status s = stub_->Observe(&ctx, req, &resp);
  EXPECT_EQ(s.error_code(), C::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("observation is required"));
  // None of the rejected observations counted.
  v1::ObserveResponse ok;
  ASSERT_TRUE(Observe(id, {0.2f, 0.3f, 0.5f}, 1.0, &ok, 1).ok());
  EXPECT_EQ(ok.step(), 1u);
}

TEST_F(ServiceTest, BadStartRequests) {
  using C = grpc::StatusCode;
  auto expect = [&](v1::StartEpisodeRequest req, C code, const std::string& substring) {
    v1::StartEpisodeResponse resp;
    grpc::Status s = Start(req, &resp);
    EXPECT_EQ(s.error_code(), code) << s.error_message();
    EXPECT_THAT(s.error_message(), HasSubstr(substring));
  };
  auto req = StartRequest();
  req.set_model("nope");
  expect(req, C::NOT_FOUND, "no object model \"nope\"; available models: test");
  req = StartRequest();
  req.set_model("");
  expect(req, C::INVALID_ARGUMENT, "model is required; available models: test");
  req = StartRequest();
  req.set_policy("telepathy");
  expect(req, C::INVALID_ARGUMENT, "unknown policy 'telepathy'");
  req = StartRequest();
  req.set_arm(v1::ARM_UNSPECIFIED);
  expect(req, C::INVALID_ARGUMENT, "arm must be ARM_LEFT or ARM_RIGHT");
  req = StartRequest();
  req.set_max_steps(1001);
  expect(req, C::INVALID_ARGUMENT, "max_steps 1001 is out of range 1..1000");
  req = StartRequest();
  req.set_belief_update(v1::BELIEF_UPDATE_DIRICHLET);
  expect(req, C::FAILED_PRECONDITION, "has no Dirichlet parameters");
  req = StartRequest();
  req.set_confidence_stop(1.5);
  expect(req, C::INVALID_ARGUMENT, "confidence_stop");
  req = StartRequest();
  req.set_initial_wrist_angle(-2.0);
  expect(req, C::INVALID_ARGUMENT, "initial_angle = -2 is outside");
}

TEST_F(ServiceTest, UnknownMalformedAndExpiredEpisodes) {
  using C = grpc::StatusCode;
  const std::string unknown = "ep_" + server_->store().instance() + "0123456789abcdef01234567";
  ExpectObserveError(unknown, {1, 1, 1}, 1.0, C::NOT_FOUND,
                     "no episode " + unknown + "; it was never started on this replica");
  const std::string lost = "ep_0123456789abcdef0123456789abcdef";
  ExpectObserveError(lost, {1, 1, 1}, 1.0, C::NOT_FOUND, "was lost with its replica");
  ExpectObserveError("ep_zz", {1, 1, 1}, 1.0, C::INVALID_ARGUMENT, "is malformed");
  ExpectObserveError("", {1, 1, 1}, 1.0, C::INVALID_ARGUMENT, "episode_id is required");

  std::string id = StartOk();
  clock_.Advance(absl::Seconds(61));
  ExpectObserveError(id, {1, 1, 1}, 1.0, C::NOT_FOUND,
                     "episode " + id + " expired at 2026-01-01T00:01:00.000Z after 60 s idle");
  EXPECT_THAT(server_->metrics().Scrape(),
              HasSubstr("rubi_episodes_ended_total{reason=\"expired\"} 1"));
}

TEST_F(ServiceTest, StepMismatchIsAborted) {
  std::string id = StartOk(6);
  v1::ObserveResponse r;
  ASSERT_TRUE(Observe(id, {1, 1, 1}, 1.0, &r, 1).ok());
  // A second client that also thinks it sends step 1 (or a late retry).
  grpc::Status s = Observe(id, {1, 1, 1}, 1.0, &r, 1);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::ABORTED);
  EXPECT_THAT(s.error_message(), HasSubstr("episode is at step 1; this observation says step 1"));
  ASSERT_TRUE(Observe(id, {1, 1, 1}, 1.0, &r, 2).ok());
}

TEST_F(ServiceTest, CapacityIsResourceExhausted) {
  server_.reset();
  StartServer(/*max_episodes=*/2);
  StartOk();
  StartOk();
  v1::StartEpisodeResponse resp;
  grpc::Status s = Start(StartRequest(), &resp);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_EQ(s.error_message(),
            "rubid holds its maximum of 2 open episodes; end finished episodes or raise "
            "episodes.capacity");
}

TEST_F(ServiceTest, GetModelInfo) {
  v1::GetModelInfoRequest req;
  v1::GetModelInfoResponse resp;
  grpc::ClientContext ctx;
  ASSERT_TRUE(stub_->GetModelInfo(&ctx, req, &resp).ok());
  ASSERT_EQ(resp.models_size(), 1);
  const v1::ModelInfo& m = resp.models(0);
  EXPECT_EQ(m.name(), "test");
  EXPECT_EQ(m.num_labels(), 3u);
  EXPECT_THAT(m.labels(), ::testing::ElementsAre("obj0", "obj1", "obj2"));
  EXPECT_EQ(m.action_kind(), "relative");
  EXPECT_EQ(m.action_values_size(), 4);
  ASSERT_EQ(m.arms_size(), 2);
  EXPECT_EQ(m.arms(1).arm(), v1::ARM_RIGHT);
  EXPECT_THAT(m.policies(), ::testing::Contains("sequential"));
  EXPECT_FALSE(m.has_dirichlet());
  EXPECT_FALSE(m.has_observation_model());

  req.set_model("missing");
  grpc::ClientContext ctx2;
  grpc::Status s = stub_->GetModelInfo(&ctx2, req, &resp);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_THAT(s.error_message(), HasSubstr("available models: test"));
}

// --- StreamEpisode ---------------------------------------------------------

using Stream = grpc::ClientReaderWriter<v1::EpisodeStreamRequest, v1::EpisodeStreamResponse>;

v1::EpisodeStreamRequest ObserveMsg(std::vector<float> belief, double angle) {
  v1::EpisodeStreamRequest m;
  m.mutable_observe()->set_wrist_angle(angle);
  for (float p : belief) m.mutable_observe()->mutable_belief()->add_probabilities(p);
  return m;
}

TEST_F(ServiceTest, StreamingWholeEpisode) {
  grpc::ClientContext ctx;
  SetDeadline(&ctx, 10);
  std::unique_ptr<Stream> stream = stub_->StreamEpisode(&ctx);
  v1::EpisodeStreamRequest start;
  *start.mutable_start() = StartRequest(2);
  v1::EpisodeStreamResponse resp;
  ASSERT_TRUE(stream->Write(start));
  ASSERT_TRUE(stream->Read(&resp));
  ASSERT_TRUE(resp.has_started());
  const std::string id = resp.started().episode_id();
  // The stream ends after this long without a message (stream_limits_test.cc).
  EXPECT_DOUBLE_EQ(resp.started().idle_timeout_seconds(), 60.0);

  // A unary client cannot drive a stream-bound episode.
  ExpectObserveError(id, {1, 1, 1}, 1.0, grpc::StatusCode::FAILED_PRECONDITION,
                     "is driven by a StreamEpisode stream");

  // A bad observation is answered with an error; the stream goes on.
  ASSERT_TRUE(stream->Write(ObserveMsg({1, 1}, 1.0)));
  ASSERT_TRUE(stream->Read(&resp));
  ASSERT_TRUE(resp.has_error());
  EXPECT_EQ(resp.error().code(), 3);
  EXPECT_THAT(resp.error().message(), HasSubstr("belief has 2 entries"));

  // Idle for less than the idle timeout (60 s) does not end the stream.
  clock_.Advance(absl::Seconds(50));
  ASSERT_TRUE(stream->Write(ObserveMsg({0.1f, 0.1f, 0.8f}, 1.0)));
  ASSERT_TRUE(stream->Read(&resp));
  ASSERT_TRUE(resp.has_observed()) << resp.DebugString();
  EXPECT_EQ(resp.observed().step(), 1u);
  EXPECT_NEAR(resp.observed().confidence(), 0.8, 1e-6);
  ASSERT_TRUE(resp.observed().has_next_action());
  double angle = resp.observed().next_action().target_angle();

  auto second = ObserveMsg({0.1f, 0.1f, 0.8f}, angle);
  second.mutable_observe()->set_episode_id(id);  // allowed: it is this stream's id
  ASSERT_TRUE(stream->Write(second));
  ASSERT_TRUE(stream->Read(&resp));
  ASSERT_TRUE(resp.has_observed());
  EXPECT_TRUE(resp.observed().done());
  EXPECT_EQ(resp.observed().done_reason(), v1::DONE_REASON_BUDGET);
  EXPECT_NEAR(resp.observed().confidence(), 0.64 / 0.66, 1e-5);

  v1::EpisodeStreamRequest end;
  end.mutable_end();
  ASSERT_TRUE(stream->Write(end));
  ASSERT_TRUE(stream->Read(&resp));
  ASSERT_TRUE(resp.has_ended());
  EXPECT_EQ(resp.ended().summary().steps(), 2u);
  EXPECT_EQ(resp.ended().summary().final_label(), "obj2");
  stream->WritesDone();
  grpc::Status s = stream->Finish();
  EXPECT_TRUE(s.ok()) << s.error_message();
  ExpectObserveError(id, {1, 1, 1}, 1.0, grpc::StatusCode::NOT_FOUND, "was ended at");
  // The reactor records the stream in OnDone, which gRPC may run just after
  // the client's Finish returns: wait for it (bounded).
  const std::string want = "rubi_rpc_requests_total{code=\"OK\",method=\"StreamEpisode\"} 1";
  for (int i = 0; i < 200 && server_->metrics().Scrape().find(want) == std::string::npos; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_THAT(server_->metrics().Scrape(), HasSubstr(want));
}

TEST_F(ServiceTest, ClosingTheStreamEndsTheEpisode) {
  grpc::ClientContext ctx;
  SetDeadline(&ctx, 10);
  auto stream = stub_->StreamEpisode(&ctx);
  v1::EpisodeStreamRequest start;
  *start.mutable_start() = StartRequest(5);
  v1::EpisodeStreamResponse resp;
  ASSERT_TRUE(stream->Write(start));
  ASSERT_TRUE(stream->Read(&resp));
  const std::string id = resp.started().episode_id();
  stream->WritesDone();
  EXPECT_TRUE(stream->Finish().ok());
  ExpectObserveError(id, {1, 1, 1}, 1.0, grpc::StatusCode::NOT_FOUND, "when its stream closed");
  EXPECT_EQ(server_->store().size(), 0u);
  EXPECT_THAT(server_->metrics().Scrape(),
              HasSubstr("rubi_episodes_ended_total{reason=\"stream_closed\"} 1"));
}

TEST_F(ServiceTest, StreamProtocolViolationsFinishTheStream) {
  {  // observe before start
    grpc::ClientContext ctx;
    SetDeadline(&ctx);
    auto stream = stub_->StreamEpisode(&ctx);
    stream->Write(ObserveMsg({1, 1, 1}, 1.0));
    v1::EpisodeStreamResponse resp;
    EXPECT_FALSE(stream->Read(&resp));
    grpc::Status s = stream->Finish();
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_THAT(s.error_message(),
                HasSubstr("first message on a StreamEpisode stream must carry start"));
  }
  {  // a second start
    grpc::ClientContext ctx;
    SetDeadline(&ctx);
    auto stream = stub_->StreamEpisode(&ctx);
    v1::EpisodeStreamRequest start;
    *start.mutable_start() = StartRequest();
    v1::EpisodeStreamResponse resp;
    ASSERT_TRUE(stream->Write(start));
    ASSERT_TRUE(stream->Read(&resp));
    stream->Write(start);
    EXPECT_FALSE(stream->Read(&resp));
    grpc::Status s = stream->Finish();
    EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
    EXPECT_THAT(s.error_message(), HasSubstr("already started episode"));
  }
  {  // a failed start finishes with its own status
    grpc::ClientContext ctx;
    SetDeadline(&ctx);
    auto stream = stub_->StreamEpisode(&ctx);
    v1::EpisodeStreamRequest start;
    *start.mutable_start() = StartRequest();
    start.mutable_start()->set_model("nope");
    stream->Write(start);
    v1::EpisodeStreamResponse resp;
    EXPECT_FALSE(stream->Read(&resp));
    EXPECT_EQ(stream->Finish().error_code(), grpc::StatusCode::NOT_FOUND);
  }
  EXPECT_EQ(server_->store().size(), 0u);
}

}  // namespace
}  // namespace rubi::server
