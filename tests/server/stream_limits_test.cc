// Streams that go quiet and clients that hold too much, against an
// in-process rubid on 127.0.0.1:0 (real clock, no face models):
//   - StreamEpisode streams that send nothing for the idle timeout end with
//     DEADLINE_EXCEEDED saying so, their episodes are ended (as expired) and
//     the episode capacity they held is free again; a stream that keeps
//     sending is not ended;
//   - a StreamFrames stream with no frame for limits.frame_stream_idle_seconds
//     ends the same way;
//   - limits.streams_per_client and limits.episodes_per_client: past the cap
//     RESOURCE_EXHAUSTED names the limit and the client key; another client
//     (connection) is not affected; ending streams or episodes frees slots.
#include <chrono>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "rubi/v1/perception.grpc.pb.h"
#include "tests/server/inprocess_rubid.h"
#include "tests/server/rubid_test_util.h"

namespace rubi::testing {
namespace {

using ::testing::HasSubstr;
using Stream = grpc::ClientReaderWriter<v1::EpisodeStreamRequest, v1::EpisodeStreamResponse>;

v1::StartEpisodeRequest StartRequest() {
  v1::StartEpisodeRequest req;
  req.set_arm(v1::ARM_RIGHT);
  req.set_model("test");
  req.set_policy("sequential");
  req.set_max_steps(50);
  return req;
}

v1::EpisodeStreamRequest StartMsg() {
  v1::EpisodeStreamRequest m;
  *m.mutable_start() = StartRequest();
  return m;
}

v1::EpisodeStreamRequest ObserveMsg() {
  v1::EpisodeStreamRequest m;
  m.mutable_observe()->set_wrist_angle(1.0);
  for (float p : {0.2f, 0.3f, 0.5f}) m.mutable_observe()->mutable_belief()->add_probabilities(p);
  return m;
}

// A StreamEpisode stream with its own context, on `stub`.
struct OpenStream {
  explicit OpenStream(v1::ActiveRecognition::Stub* stub) {
    SetDeadline(&ctx, 60);
    stream = stub->StreamEpisode(&ctx);
  }
  grpc::ClientContext ctx;
  std::unique_ptr<Stream> stream;
};

class StreamLimitsTest : public ::testing::Test {
 protected:
  void Start(void (*adjust)(server::Config&)) {
    server::Config c = InProcessConfig();
    adjust(c);
    auto s = StartInProcess(c);
    ASSERT_TRUE(s.ok()) << s.status();
    server_ = *std::move(s);
    stub_ = MakeStub(server_->port());
  }
  // A stub on a connection of its own (another client key without credentials).
  std::unique_ptr<v1::ActiveRecognition::Stub> OtherClient() {
    grpc::ChannelArguments args;
    args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
    args.SetInt("rubi.test.client", ++clients_);
    return v1::ActiveRecognition::NewStub(grpc::CreateCustomChannel(
        "127.0.0.1:" + std::to_string(server_->port()), grpc::InsecureChannelCredentials(), args));
  }
  grpc::Status StartUnary(v1::ActiveRecognition::Stub* stub, std::string* id = nullptr) {
    grpc::ClientContext ctx;
    SetDeadline(&ctx);
    v1::StartEpisodeResponse resp;
    grpc::Status s = stub->StartEpisode(&ctx, StartRequest(), &resp);
    if (id != nullptr) *id = resp.episode_id();
    return s;
  }
  grpc::Status EndUnary(const std::string& id) {
    grpc::ClientContext ctx;
    SetDeadline(&ctx);
    v1::EndEpisodeRequest req;
    req.set_episode_id(id);
    v1::EndEpisodeResponse resp;
    return stub_->EndEpisode(&ctx, req, &resp);
  }

  std::unique_ptr<server::RubidServer> server_;
  std::unique_ptr<v1::ActiveRecognition::Stub> stub_;
  int clients_ = 0;
};

TEST_F(StreamLimitsTest, IdleEpisodeStreamsEndAndFreeTheirCapacity) {
  Start([](server::Config& c) {
    c.idle_timeout_seconds = 1.0;
    c.max_episodes = 3;
  });
  std::vector<std::unique_ptr<OpenStream>> streams;
  std::vector<std::string> ids;
  for (int i = 0; i < 3; ++i) {
    streams.push_back(std::make_unique<OpenStream>(stub_.get()));
    ASSERT_TRUE(streams.back()->stream->Write(StartMsg()));
    v1::EpisodeStreamResponse resp;
    ASSERT_TRUE(streams.back()->stream->Read(&resp));
    ASSERT_TRUE(resp.has_started()) << resp.DebugString();
    EXPECT_DOUBLE_EQ(resp.started().idle_timeout_seconds(), 1.0);
    ids.push_back(resp.started().episode_id());
  }
  EXPECT_EQ(server_->store().size(), 3u);
  grpc::Status full = StartUnary(stub_.get());
  EXPECT_EQ(full.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << "capacity 3 is held";

  // The three send nothing: each ends within the timeout plus a sweep.
  const auto sent_last = std::chrono::steady_clock::now();
  for (size_t i = 0; i < streams.size(); ++i) {
    v1::EpisodeStreamResponse resp;
    EXPECT_FALSE(streams[i]->stream->Read(&resp)) << "stream " << i << " was not ended";
    grpc::Status s = streams[i]->stream->Finish();
    EXPECT_EQ(s.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED) << s.error_message();
    EXPECT_THAT(s.error_message(), HasSubstr("no message on this StreamEpisode stream for 1 s"));
    EXPECT_THAT(s.error_message(), HasSubstr("episode " + ids[i] + " was ended"));
  }
  const double waited =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - sent_last).count();
  EXPECT_LT(waited, 5.0) << "idle streams must end about 1 s after their last message";
  EXPECT_EQ(server_->store().size(), 0u);
  EXPECT_THAT(server_->metrics().Scrape(),
              HasSubstr("rubi_streams_idle_closed_total{stream=\"episode\"} 3"));
  EXPECT_THAT(server_->metrics().Scrape(),
              HasSubstr("rubi_episodes_ended_total{reason=\"expired\"} 3"));

  // The capacity is free again, and a chatty stream is not ended.
  OpenStream chatty(stub_.get());
  ASSERT_TRUE(chatty.stream->Write(StartMsg()));
  v1::EpisodeStreamResponse resp;
  ASSERT_TRUE(chatty.stream->Read(&resp));
  ASSERT_TRUE(resp.has_started()) << resp.DebugString();
  std::string unary_id;
  ASSERT_TRUE(StartUnary(stub_.get(), &unary_id).ok());
  for (int i = 0; i < 8; ++i) {  // 2.4 s of messages, 300 ms apart
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    ASSERT_TRUE(chatty.stream->Write(ObserveMsg())) << "message " << i;
    ASSERT_TRUE(chatty.stream->Read(&resp)) << "the chatty stream was ended at message " << i;
    EXPECT_TRUE(resp.has_observed()) << resp.DebugString();
  }
  chatty.stream->WritesDone();
  EXPECT_TRUE(chatty.stream->Finish().ok());
}

TEST_F(StreamLimitsTest, IdleFrameStreamEnds) {
  Start([](server::Config& c) { c.frame_stream_idle_seconds = 1.0; });
  auto perception = v1::Perception::NewStub(grpc::CreateChannel(
      "127.0.0.1:" + std::to_string(server_->port()), grpc::InsecureChannelCredentials()));
  grpc::ClientContext ctx;
  SetDeadline(&ctx, 30);
  const auto opened = std::chrono::steady_clock::now();
  auto stream = perception->StreamFrames(&ctx);
  v1::FrameAnalysis a;
  EXPECT_FALSE(stream->Read(&a));
  grpc::Status s = stream->Finish();
  const double waited =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - opened).count();
  EXPECT_EQ(s.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED) << s.error_message();
  EXPECT_THAT(s.error_message(), HasSubstr("no frame on this StreamFrames stream for 1 s"));
  EXPECT_GE(waited, 0.9);
  EXPECT_LT(waited, 5.0);
  EXPECT_THAT(server_->metrics().Scrape(),
              HasSubstr("rubi_streams_idle_closed_total{stream=\"frames\"} 1"));
}

TEST_F(StreamLimitsTest, StreamsPerClientIsCapped) {
  Start([](server::Config& c) { c.streams_per_client = 2; });
  OpenStream a(stub_.get()), b(stub_.get());
  for (OpenStream* s : {&a, &b}) {
    ASSERT_TRUE(s->stream->Write(StartMsg()));
    v1::EpisodeStreamResponse resp;
    ASSERT_TRUE(s->stream->Read(&resp));
    ASSERT_TRUE(resp.has_started());
  }
  {
    OpenStream third(stub_.get());
    v1::EpisodeStreamResponse resp;
    third.stream->Write(StartMsg());
    EXPECT_FALSE(third.stream->Read(&resp));
    grpc::Status s = third.stream->Finish();
    EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
    EXPECT_THAT(s.error_message(), HasSubstr("limits.streams_per_client"));
    EXPECT_THAT(s.error_message(), HasSubstr("peer ipv4:127.0.0.1:"));
    EXPECT_THAT(s.error_message(), HasSubstr("already holds 2 open streams"));
  }
  EXPECT_THAT(server_->metrics().Scrape(),
              HasSubstr("rubi_client_limit_refused_total{limit=\"streams\"} 1"));
  // Another connection is another client.
  auto other = OtherClient();
  OpenStream elsewhere(other.get());
  ASSERT_TRUE(elsewhere.stream->Write(StartMsg()));
  v1::EpisodeStreamResponse resp;
  ASSERT_TRUE(elsewhere.stream->Read(&resp));
  EXPECT_TRUE(resp.has_started()) << resp.DebugString();
  // Closing one frees its slot.
  a.stream->WritesDone();
  EXPECT_TRUE(a.stream->Finish().ok());
  bool reopened = false;
  for (int attempt = 0; attempt < 50 && !reopened; ++attempt) {  // OnDone runs asynchronously
    OpenStream again(stub_.get());
    if (again.stream->Write(StartMsg()) && again.stream->Read(&resp) && resp.has_started()) {
      reopened = true;
      again.stream->WritesDone();
      again.stream->Finish().IgnoreError();
    } else {
      again.stream->Finish().IgnoreError();
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  }
  EXPECT_TRUE(reopened) << "the closed stream's slot was never released";
  b.stream->WritesDone();
  b.stream->Finish().IgnoreError();
  elsewhere.stream->WritesDone();
  elsewhere.stream->Finish().IgnoreError();
}

TEST_F(StreamLimitsTest, EpisodesPerClientIsCapped) {
  Start([](server::Config& c) { c.episodes_per_client = 3; });
  std::vector<std::string> ids(3);
  for (auto& id : ids) ASSERT_TRUE(StartUnary(stub_.get(), &id).ok());
  grpc::Status s = StartUnary(stub_.get());
  EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_THAT(s.error_message(), HasSubstr("already holds 3 open episodes"));
  EXPECT_THAT(s.error_message(), HasSubstr("limits.episodes_per_client"));
  EXPECT_THAT(s.error_message(), HasSubstr("peer ipv4:127.0.0.1:"));
  // A stream's episode counts too.
  {
    OpenStream st(stub_.get());
    ASSERT_TRUE(st.stream->Write(StartMsg()));
    v1::EpisodeStreamResponse resp;
    EXPECT_FALSE(st.stream->Read(&resp));
    grpc::Status fs = st.stream->Finish();
    EXPECT_EQ(fs.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
    EXPECT_THAT(fs.error_message(), HasSubstr("limits.episodes_per_client"));
  }
  EXPECT_THAT(server_->metrics().Scrape(),
              HasSubstr("rubi_client_limit_refused_total{limit=\"episodes\"} 2"));
  // Another client is not affected.
  auto other = OtherClient();
  EXPECT_TRUE(StartUnary(other.get()).ok());
  // Ending one frees one.
  ASSERT_TRUE(EndUnary(ids[0]).ok());
  EXPECT_TRUE(StartUnary(stub_.get()).ok());
  EXPECT_EQ(StartUnary(stub_.get()).error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
}

}  // namespace
}  // namespace rubi::testing
