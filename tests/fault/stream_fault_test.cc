// Clients that misbehave on bidi streams against a real rubid process:
//   - a client process holding open StreamEpisode (and, with the face
//     models, StreamFrames) streams is SIGKILLed: rubid closes every episode
//     of those streams (rubi_episodes_active back to what it was, each counted
//     as stream_closed), finishes every StreamFrames reactor, and a client
//     running unary episodes meanwhile never sees an error;
//   - streams cancelled mid-episode by a live client release their episodes;
//   - a client that writes StreamEpisode requests and never reads a response
//     is stopped by flow control: its writes stall, rubid's resident memory
//     stays bounded, and other clients are served meanwhile.
// The client process is this binary re-executed with RUBI_FAULT_CHILD_PORT
// set (see main() below), so the kill is a real vanished peer: the kernel
// closes its sockets.
#include <atomic>
#include <fstream>
#include <regex>
#include <thread>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "rubi/v1/perception.grpc.pb.h"
#include "tests/server/face_test_util.h"
#include "tests/server/rubid_test_util.h"
#include "tests/unit/test_models.h"

namespace rubi::testing {
namespace {

constexpr int kChildStreams = 6;

// The value of one series in a /metrics scrape (-1 when absent).
double Metric(int metrics_port, const std::string& series) {
  const std::string text = HttpGet(metrics_port, "/metrics");
  size_t at = 0;
  while ((at = text.find(series, at)) != std::string::npos) {
    const bool line_start = at == 0 || text[at - 1] == '\n';
    const size_t end = at + series.size();
    if (line_start && end < text.size() && text[end] == ' ') {
      return std::strtod(text.c_str() + end + 1, nullptr);
    }
    at = end;
  }
  return -1;
}

// Polls until `series` equals `want` (bounded); returns the last value.
double WaitMetric(int port, const std::string& series, double want, int seconds = 15) {
  auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(seconds);
  double v = Metric(port, series);
  while (v != want && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    v = Metric(port, series);
  }
  return v;
}

// Resident memory of the rubid whose command line names `dir`, in KiB.
long RssKib(const fs::path& dir) {
  for (const auto& e : fs::directory_iterator("/proc")) {
    const std::string pid = e.path().filename().string();
    if (pid.find_first_not_of("0123456789") != std::string::npos) continue;
    std::ifstream cmd(e.path() / "cmdline");
    std::string cmdline(std::istreambuf_iterator<char>(cmd), {});
    if (cmdline.rfind(RUBID_PATH, 0) != 0 || cmdline.find(dir.string()) == std::string::npos) {
      continue;
    }
    std::ifstream status(e.path() / "status");
    std::string line;
    while (std::getline(status, line)) {
      if (line.rfind("VmRSS:", 0) == 0) return std::atol(line.c_str() + 6);
    }
  }
  return -1;
}

v1::EpisodeStreamRequest StartMsg() {
  v1::EpisodeStreamRequest r;
  r.mutable_start()->set_model("test");
  r.mutable_start()->set_arm(v1::ARM_LEFT);
  r.mutable_start()->set_max_steps(50);
  return r;
}

v1::EpisodeStreamRequest ObserveMsg(size_t n_probs) {
  v1::EpisodeStreamRequest r;
  r.mutable_observe()->set_wrist_angle(1.0);
  for (size_t i = 0; i < n_probs; ++i)
    r.mutable_observe()->mutable_belief()->add_probabilities(0.3f);
  return r;
}

// A client that keeps running unary episodes until stopped; counts errors.
class UnaryClient {
 public:
  explicit UnaryClient(int port) : stub_(MakeStub(port)) {
    thread_ = std::thread([this] { Loop(); });
  }
  ~UnaryClient() { Stop(); }
  void Stop() {
    stop_ = true;
    if (thread_.joinable()) thread_.join();
  }
  int ok() const { return ok_; }
  const std::vector<std::string>& errors() const { return errors_; }

 private:
  void Loop() {
    while (!stop_) {
      grpc::ClientContext c1;
      SetDeadline(&c1, 5);
      v1::StartEpisodeResponse started;
      grpc::Status s = stub_->StartEpisode(&c1, StartMsg().start(), &started);
      if (s.ok()) {
        grpc::ClientContext c2;
        SetDeadline(&c2, 5);
        v1::ObserveRequest obs = ObserveMsg(3).observe();
        obs.set_episode_id(started.episode_id());
        v1::ObserveResponse observed;
        s = stub_->Observe(&c2, obs, &observed);
      }
      if (s.ok()) {
        grpc::ClientContext c3;
        SetDeadline(&c3, 5);
        v1::EndEpisodeRequest end;
        end.set_episode_id(started.episode_id());
        v1::EndEpisodeResponse ended;
        s = stub_->EndEpisode(&c3, end, &ended);
      }
      if (s.ok()) {
        ++ok_;
      } else {
        errors_.push_back(s.error_message());
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
  }
  std::unique_ptr<v1::ActiveRecognition::Stub> stub_;
  std::atomic<bool> stop_{false};
  std::atomic<int> ok_{0};
  std::vector<std::string> errors_;
  std::thread thread_;
};

class StreamFaultTest : public ::testing::Test {
 protected:
  void SetUp() override {
    faces_ = HaveFaceModels();
    // "wide": 2000 labels, so an answer with the whole posterior (~40 KB) is
    // larger than its request and a client that does not read fills its
    // receive window within a few dozen answers.
    aor::testing::TestModelSpec wide;
    wide.name = "wide";
    wide.num_labels = 2000;
    absl::Status saved = aor::SaveObjectModel(aor::testing::MakeTestModel(wide),
                                              rubid_.dir() / "wide", "fault test\n");
    ASSERT_TRUE(saved.ok()) << saved;
    rubid_.Start({"--model-dir", WriteTestModel(rubid_.dir()).string(), "--model-dir",
                  (rubid_.dir() / "wide").string(), "--faces", faces_ ? "true" : "false",
                  "--faceapi-dir", FaceApiDir().string(), "--face-workers", "2", "--log-level",
                  "warn"});
    ASSERT_GT(rubid_.port(), 0);
  }

  // This binary in child mode against rubid; returns its pid once it has
  // opened its streams (or -1).
  pid_t SpawnChild(const fs::path& ready) {
    // Everything the child needs is built before fork (no allocation after).
    std::vector<std::string> env_s = {
        "RUBI_FAULT_CHILD_PORT=" + std::to_string(rubid_.port()),
        "RUBI_FAULT_CHILD_READY=" + ready.string(),
        std::string("RUBI_FAULT_CHILD_FACES=") + (faces_ ? "1" : "0")};
    std::vector<char*> env;
    for (auto& e : env_s) env.push_back(e.data());
    env.push_back(nullptr);
    char arg0[] = "stream_fault_child";
    char* argv[] = {arg0, nullptr};
    pid_t pid = fork();
    if (pid == 0) {
      execve("/proc/self/exe", argv, env.data());
      _exit(127);
    }
    auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
    while (!fs::exists(ready) && std::chrono::steady_clock::now() < deadline) {
      int st = 0;
      if (waitpid(pid, &st, WNOHANG) == pid) return -1;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return fs::exists(ready) ? pid : -1;
  }

  RubidProcess rubid_;
  bool faces_ = false;
};

TEST_F(StreamFaultTest, KilledClientProcessReleasesItsStreams) {
  const int mport = rubid_.metrics_port();
  const std::string closed = "rubi_episodes_ended_total{reason=\"stream_closed\"}";
  const std::string frames_cancelled =
      "rubi_rpc_requests_total{code=\"CANCELLED\",method=\"StreamFrames\"}";
  ASSERT_EQ(Metric(mport, "rubi_episodes_active"), 0);
  const double cancelled_before = Metric(mport, frames_cancelled);
  UnaryClient other(rubid_.port());

  pid_t child = SpawnChild(rubid_.dir() / "child_ready");
  ASSERT_GT(child, 0) << "the client process did not open its streams";
  // The unary client's own episode may be open at the instant of a scrape.
  const double active = Metric(mport, "rubi_episodes_active");
  EXPECT_GE(active, kChildStreams);
  EXPECT_LE(active, kChildStreams + 1);
  EXPECT_EQ(Metric(mport, closed), 0);

  kill(child, SIGKILL);
  waitpid(child, nullptr, 0);

  EXPECT_EQ(WaitMetric(mport, closed, kChildStreams), kChildStreams)
      << "every episode of the vanished client is closed as stream_closed";
  other.Stop();
  EXPECT_EQ(WaitMetric(mport, "rubi_episodes_active", 0), 0);
  if (faces_) {
    // Both StreamFrames reactors finished (their call is recorded on OnDone).
    EXPECT_EQ(WaitMetric(mport, frames_cancelled, std::max(0.0, cancelled_before) + 2),
              std::max(0.0, cancelled_before) + 2);
  }
  EXPECT_GT(other.ok(), 0);
  EXPECT_THAT(other.errors(), ::testing::IsEmpty());
}

TEST_F(StreamFaultTest, CancelledStreamsReleaseTheirEpisodes) {
  const int mport = rubid_.metrics_port();
  auto stub = MakeStub(rubid_.port());
  constexpr int kStreams = 8;
  std::vector<std::unique_ptr<grpc::ClientContext>> ctxs;
  std::vector<std::unique_ptr<
      grpc::ClientReaderWriter<v1::EpisodeStreamRequest, v1::EpisodeStreamResponse>>>
      streams;
  for (int i = 0; i < kStreams; ++i) {
    ctxs.push_back(std::make_unique<grpc::ClientContext>());
    SetDeadline(ctxs.back().get(), 60);
    streams.push_back(stub->StreamEpisode(ctxs.back().get()));
    v1::EpisodeStreamResponse resp;
    ASSERT_TRUE(streams.back()->Write(StartMsg()));
    ASSERT_TRUE(streams.back()->Read(&resp));
    ASSERT_TRUE(resp.has_started());
    ASSERT_TRUE(streams.back()->Write(ObserveMsg(3)));
    ASSERT_TRUE(streams.back()->Read(&resp));
    ASSERT_TRUE(resp.has_observed()) << resp.ShortDebugString();
  }
  EXPECT_EQ(Metric(mport, "rubi_episodes_active"), kStreams);
  // Half are cancelled mid-episode, with an observation written and unread.
  for (int i = 0; i < kStreams / 2; ++i) {
    streams[i]->Write(ObserveMsg(3));
    ctxs[i]->TryCancel();
    EXPECT_EQ(streams[i]->Finish().error_code(), grpc::StatusCode::CANCELLED);
  }
  EXPECT_EQ(WaitMetric(mport, "rubi_episodes_active", kStreams / 2), kStreams / 2);
  // The others still work.
  for (int i = kStreams / 2; i < kStreams; ++i) {
    v1::EpisodeStreamResponse resp;
    ASSERT_TRUE(streams[i]->Write(ObserveMsg(3)));
    ASSERT_TRUE(streams[i]->Read(&resp));
    EXPECT_TRUE(resp.has_observed());
    streams[i]->WritesDone();
    EXPECT_TRUE(streams[i]->Finish().ok());
  }
  EXPECT_EQ(WaitMetric(mport, "rubi_episodes_active", 0), 0);
  EXPECT_EQ(Metric(mport, "rubi_episodes_ended_total{reason=\"stream_closed\"}"), kStreams);
}

TEST_F(StreamFaultTest, ClientThatNeverReadsIsStoppedByFlowControl) {
  const int mport = rubid_.metrics_port();
  const long rss_before = RssKib(rubid_.dir());
  ASSERT_GT(rss_before, 0) << "cannot find rubid's /proc entry";
  auto stub = MakeStub(rubid_.port());
  grpc::ClientContext ctx;
  SetDeadline(&ctx, 60);
  auto stream = stub->StreamEpisode(&ctx);
  v1::EpisodeStreamResponse resp;
  v1::EpisodeStreamRequest start = StartMsg();
  start.mutable_start()->set_model("wide");
  start.mutable_start()->set_max_steps(1000);
  start.mutable_start()->set_non_repeated_visits(false);
  ASSERT_TRUE(stream->Write(start));
  ASSERT_TRUE(stream->Read(&resp));
  ASSERT_TRUE(resp.has_started()) << resp.ShortDebugString();

  // Each answer carries all 2000 labels and the posterior; without flow
  // control rubid would keep reading (and answering into memory) at loopback
  // speed for as long as the client writes.
  v1::EpisodeStreamRequest big = ObserveMsg(2000);
  big.mutable_observe()->set_top_k(2000);
  big.mutable_observe()->set_include_posterior(true);
  const size_t msg_bytes = big.ByteSizeLong();
  std::atomic<int64_t> written{0};
  std::thread writer([&] {
    while (stream->Write(big)) ++written;
  });
  // Wait until the writer has stalled: no progress for a whole second.
  int64_t last = -1;
  auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  while (std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::seconds(1));
    const int64_t now = written.load();
    if (now == last) break;
    last = now;
  }
  const int64_t stalled_at = written.load();
  EXPECT_EQ(stalled_at, last) << "the never-reading client's writes did not stall in 20 s";
  const double sent_mb = static_cast<double>(stalled_at) * msg_bytes / (1 << 20);
  std::printf("writes stalled after %lld requests (%.1f MiB)\n", static_cast<long long>(stalled_at),
              sent_mb);
  EXPECT_LT(sent_mb, 64.0);

  // Another client is served while the slow one is stuck.
  {
    auto other = MakeStub(rubid_.port());
    grpc::ClientContext c;
    SetDeadline(&c, 5);
    v1::GetModelInfoResponse info;
    grpc::Status s = other->GetModelInfo(&c, v1::GetModelInfoRequest(), &info);
    EXPECT_TRUE(s.ok()) << s.error_message();
    grpc::ClientContext c2;
    SetDeadline(&c2, 5);
    v1::StartEpisodeResponse started;
    EXPECT_TRUE(other->StartEpisode(&c2, StartMsg().start(), &started).ok());
  }
  const long rss_stalled = RssKib(rubid_.dir());
  std::printf("rubid RSS %ld KiB before, %ld KiB while the client is stalled\n", rss_before,
              rss_stalled);
  // Bounded: flow-control windows and one message in hand, not what was sent.
  EXPECT_LT(rss_stalled - rss_before, 128 * 1024);

  ctx.TryCancel();
  writer.join();
  stream->Finish().IgnoreError();
  // The stream's episode is released (the other client's unary one remains).
  EXPECT_EQ(WaitMetric(mport, "rubi_episodes_ended_total{reason=\"stream_closed\"}", 1), 1);
  EXPECT_EQ(WaitMetric(mport, "rubi_episodes_active", 1), 1);
}

// Child mode: open the streams, report ready, then wait to be killed.
int ChildMain(int port, const std::string& ready, bool faces) {
  auto channel = Channel(port);
  auto ar = v1::ActiveRecognition::NewStub(channel);
  std::vector<std::unique_ptr<grpc::ClientContext>> ctxs;
  std::vector<std::unique_ptr<
      grpc::ClientReaderWriter<v1::EpisodeStreamRequest, v1::EpisodeStreamResponse>>>
      eps;
  for (int i = 0; i < kChildStreams; ++i) {
    ctxs.push_back(std::make_unique<grpc::ClientContext>());
    eps.push_back(ar->StreamEpisode(ctxs.back().get()));
    v1::EpisodeStreamResponse resp;
    if (!eps.back()->Write(StartMsg()) || !eps.back()->Read(&resp) || !resp.has_started()) return 3;
    eps.back()->Write(ObserveMsg(3));  // left unread
  }
  auto perception = v1::Perception::NewStub(channel);
  std::vector<std::unique_ptr<grpc::ClientReaderWriter<v1::Frame, v1::FrameAnalysis>>> frames;
  if (faces) {
    const std::string photo = ReadFile(DemoDir() / "sample1.jpg");
    for (int i = 0; i < 2; ++i) {
      ctxs.push_back(std::make_unique<grpc::ClientContext>());
      frames.push_back(perception->StreamFrames(ctxs.back().get()));
      for (int k = 1; k <= 3; ++k) {
        v1::Frame f = MakeFrame(Encoded(photo), "fault-room", k);
        f.set_drop_policy(v1::DROP_POLICY_WAIT);
        if (!frames.back()->Write(f)) return 4;
      }
    }
  }
  std::ofstream(ready) << "ready\n";
  std::this_thread::sleep_for(std::chrono::seconds(60));  // killed long before
  return 5;
}

}  // namespace
}  // namespace rubi::testing

int main(int argc, char** argv) {
  if (const char* port = std::getenv("RUBI_FAULT_CHILD_PORT")) {
    const char* faces = std::getenv("RUBI_FAULT_CHILD_FACES");
    return rubi::testing::ChildMain(std::atoi(port), std::getenv("RUBI_FAULT_CHILD_READY"),
                                    faces != nullptr && faces[0] == '1');
  }
  ::testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
