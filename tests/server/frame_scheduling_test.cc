// Frames under load against an in-process, face-enabled rubid (skipped
// without the face-api weights under var/models/face-api):
//   - the reproduction: 30 frames with a 200 ms deadline while
//     another client keeps rubid busy. Frames past their deadline end
//     DEADLINE_EXCEEDED and store nothing: the sightings stored equal the
//     faces of the frames answered OK (before: 24 DEADLINE_EXCEEDED and 60
//     sightings stored, most of them for frames nobody got an answer for);
//   - cancelled calls are not analysed or stored either;
//   - limits.frame_queue: past it RESOURCE_EXHAUSTED saying the replica is
//     overloaded, counted in rubi_frames_shed_total;
//   - fairness: a small-frame client's p99 with another client flooding
//     big frames stays within 2x of its p99 alone (loadtest/fairness.h,
//     solo and flooded phases alternating in one run; the best of three
//     runs, since the machine is shared).
#include <atomic>
#include <regex>
#include <thread>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "loadtest/fairness.h"
#include "tests/server/face_test_util.h"

namespace rubi::testing {
namespace {

using ::testing::HasSubstr;

// Sum of every `name{...} value` line of a scrape (all label values).
double SumSeries(const std::string& scrape, const std::string& name) {
  double sum = 0;
  std::regex line("^" + name + "\\{[^}]*\\} ([0-9.e+]+)$", std::regex::multiline);
  for (auto it = std::sregex_iterator(scrape.begin(), scrape.end(), line);
       it != std::sregex_iterator(); ++it) {
    sum += std::stod((*it)[1]);
  }
  return sum;
}

double Series(const std::string& scrape, const std::string& series) {
  const size_t at = scrape.find("\n" + series + " ");
  if (at == std::string::npos) return -1;
  return std::stod(scrape.substr(at + series.size() + 2));
}

class FrameSchedulingTest : public SharedFaceServerTest {
 protected:
  static void SetUpTestSuite() {
    StartSuiteServer([](server::Config& c) { c.frame_queue = 64; });
  }
  void SetUp() override {
    SharedFaceServerTest::SetUp();
    if (!Ready()) return;
    big_ = ReadFile(DemoDir() / "sample1.jpg");
  }
  int64_t Sightings() {
    auto n = server_->data_store().CountSightings();
    EXPECT_TRUE(n.ok()) << n.status();
    return n.ok() ? *n : -1;
  }
  double FramesFinished() { return SumSeries(server_->metrics().Scrape(), "rubi_frames_total"); }
  // Waits until `n` more frames than `before` finished on the server.
  void AwaitFrames(double before, int n) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
    while (FramesFinished() < before + n && std::chrono::steady_clock::now() < deadline) {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    EXPECT_GE(FramesFinished(), before + n) << "frames still in rubid after 120 s";
  }

  std::string big_;
};

// Faces with a sighting id in an OK answer.
int StoredFaces(const v1::FrameAnalysis& a) {
  int n = 0;
  for (const auto& f : a.faces()) n += f.sighting_id().empty() ? 0 : 1;
  return n;
}

// The operator's series (docs/operations.md): the queue's limit and workers,
// the store's own commit latency and rows, and which face models serve.
TEST_F(FrameSchedulingTest, MetricsShowQueueLimitStoreCommitsAndModels) {
  if (!Ready()) return;
  const std::string before = server_->metrics().Scrape();
  auto stub = v1::Perception::NewStub(Channel(server_->port()));
  grpc::ClientContext ctx;
  SetDeadline(&ctx, 60);
  v1::FrameAnalysis a;
  ASSERT_TRUE(stub->AnalyzeFrame(&ctx, MakeFrame(Encoded(big_), "metrics-room"), &a).ok());
  ASSERT_GT(StoredFaces(a), 0);
  const std::string after = server_->metrics().Scrape();
  EXPECT_EQ(Series(after, "rubi_frame_queue_limit"), 64);
  EXPECT_GE(Series(after, "rubi_frame_workers"), 1);
  const std::string commits = "rubi_store_commit_seconds_count{backend=\"sqlite\"}";
  const std::string rows = "rubi_store_commit_rows_total{backend=\"sqlite\"}";
  EXPECT_GT(Series(after, commits), Series(before, commits));
  EXPECT_GE(Series(after, rows) - Series(before, rows), StoredFaces(a));
  EXPECT_EQ(Series(after, "rubi_store_commit_failures_total{backend=\"sqlite\"}"), 0);
  EXPECT_EQ(Series(after, "rubi_store_commit_seconds_count{backend=\"postgres\"}"), 0);
  EXPECT_EQ(Series(after, "rubi_model_info{detail=\"detector\",kind=\"face\",name=\"tiny\"}"), 1)
      << after.substr(after.find("rubi_model_info"), 400);
  EXPECT_EQ(Series(after, "rubi_model_info{detail=\"identity\",kind=\"face\",name=\"deep\"}"), 1);
  // One per object model, plus the face detector, identity and net backend.
  EXPECT_EQ(SumSeries(after, "rubi_model_info"), Series(after, "rubi_models_loaded") + 3);
}

TEST_F(FrameSchedulingTest, FramesPastTheirDeadlineAreNotStored) {
  if (!Ready()) return;
  const int64_t sightings_before = Sightings();
  const double frames_before = FramesFinished();
  const std::string scrape_before = server_->metrics().Scrape();

  // Load: another client with 3 big frames always in flight.
  std::atomic<bool> stop{false};
  std::atomic<int> load_sent{0}, load_ok_faces{0};
  std::vector<std::thread> load;
  auto load_channel = loadgen::OwnConnection("127.0.0.1:" + std::to_string(server_->port()), 7);
  for (int t = 0; t < 3; ++t) {
    load.emplace_back([&] {
      auto stub = v1::Perception::NewStub(load_channel);
      while (!stop) {
        grpc::ClientContext ctx;
        SetDeadline(&ctx, 60);
        v1::FrameAnalysis a;
        ++load_sent;
        if (stub->AnalyzeFrame(&ctx, MakeFrame(Encoded(big_), "load-room"), &a).ok()) {
          load_ok_faces += StoredFaces(a);
        }
      }
    });
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(300));

  // The reproduction: 30 frames, 200 ms deadline each, sent 25 ms apart
  // (faster than rubid analyses them, so the early ones make it and the
  // later ones expire in the queue or in analysis).
  constexpr int kFrames = 30;
  auto stub = v1::Perception::NewStub(Channel(server_->port()));
  std::vector<grpc::Status> status(kFrames);
  std::vector<v1::FrameAnalysis> answers(kFrames);
  std::vector<std::thread> senders;
  for (int i = 0; i < kFrames; ++i) {
    senders.emplace_back([&, i] {
      grpc::ClientContext ctx;
      ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::milliseconds(200));
      status[i] =
          stub->AnalyzeFrame(&ctx, MakeFrame(Encoded(big_), "deadline-room", i), &answers[i]);
    });
    std::this_thread::sleep_for(std::chrono::milliseconds(25));
  }
  for (auto& t : senders) t.join();
  stop = true;
  for (auto& t : load) t.join();
  AwaitFrames(frames_before, kFrames + load_sent.load());

  int ok = 0, expired = 0, ok_faces = 0;
  for (int i = 0; i < kFrames; ++i) {
    if (status[i].ok()) {
      ++ok;
      ok_faces += StoredFaces(answers[i]);
    } else {
      EXPECT_EQ(status[i].error_code(), grpc::StatusCode::DEADLINE_EXCEEDED)
          << status[i].error_message();
      ++expired;
    }
  }
  std::printf("30 frames, 200 ms deadline, loaded: %d OK (%d faces), %d DEADLINE_EXCEEDED\n", ok,
              ok_faces, expired);
  EXPECT_GT(expired, 0) << "the load was too light for the reproduction";
  EXPECT_EQ(Sightings() - sightings_before, ok_faces + load_ok_faces.load())
      << "a sighting was stored for a frame that was not answered OK";
  const std::string scrape = server_->metrics().Scrape();
  EXPECT_GT(Series(scrape, "rubi_frames_total{outcome=\"deadline_exceeded\"}"),
            Series(scrape_before, "rubi_frames_total{outcome=\"deadline_exceeded\"}"))
      << "rubid never noticed a deadline";
}

TEST_F(FrameSchedulingTest, CancelledFramesAreNotAnalysedOrStored) {
  if (!Ready()) return;
  const int64_t sightings_before = Sightings();
  const double frames_before = FramesFinished();
  const std::string scrape_before = server_->metrics().Scrape();
  constexpr int kFrames = 12;
  auto stub = v1::Perception::NewStub(Channel(server_->port()));
  std::vector<grpc::Status> status(kFrames);
  std::vector<v1::FrameAnalysis> answers(kFrames);
  std::vector<std::thread> senders;
  for (int i = 0; i < kFrames; ++i) {
    senders.emplace_back([&, i] {
      grpc::ClientContext ctx;
      SetDeadline(&ctx, 60);
      // Every other call is cancelled 50 ms after it is sent: by then 12
      // big frames queue on two workers.
      std::thread canceller;
      if (i % 2 == 1) {
        canceller = std::thread([&ctx] {
          std::this_thread::sleep_for(std::chrono::milliseconds(50));
          ctx.TryCancel();
        });
      }
      status[i] = stub->AnalyzeFrame(&ctx, MakeFrame(Encoded(big_), "cancel-room", i), &answers[i]);
      if (canceller.joinable()) canceller.join();
    });
  }
  for (auto& t : senders) t.join();
  AwaitFrames(frames_before, kFrames);
  int ok_faces = 0, cancelled = 0;
  for (int i = 0; i < kFrames; ++i) {
    if (status[i].ok()) {
      ok_faces += StoredFaces(answers[i]);
    } else {
      EXPECT_EQ(status[i].error_code(), grpc::StatusCode::CANCELLED) << status[i].error_message();
      ++cancelled;
    }
  }
  EXPECT_GT(cancelled, 0);
  EXPECT_EQ(Sightings() - sightings_before, ok_faces);
  const std::string scrape = server_->metrics().Scrape();
  EXPECT_GT(Series(scrape, "rubi_frames_total{outcome=\"cancelled\"}"),
            Series(scrape_before, "rubi_frames_total{outcome=\"cancelled\"}"))
      << "no cancelled frame was skipped by rubid";
}

TEST_F(FrameSchedulingTest, SmallFramesStayFastWhileAnotherClientFloods) {
  if (!Ready()) return;
  cv::Mat img = cv::imread((DemoDir() / "sample1.jpg").string());
  ASSERT_FALSE(img.empty());
  cv::Mat small;
  cv::resize(img, small, cv::Size(), 0.25, 0.25, cv::INTER_AREA);
  std::vector<uchar> jpeg;
  ASSERT_TRUE(cv::imencode(".jpg", small, jpeg));
  loadgen::FairnessOptions o;
  o.target = "127.0.0.1:" + std::to_string(server_->port());
  o.small_image.assign(jpeg.begin(), jpeg.end());
  o.big_image = big_;
  o.samples = 30;
  o.rounds = 2;
  o.flood_calls = 4;
  double best = 1e9;
  for (int attempt = 0; attempt < 3 && best > 2.0; ++attempt) {
    loadgen::FairnessResult r = loadgen::MeasureFairness(o);
    std::printf(
        "attempt %d: robot p99 solo %.1f ms, flooded %.1f ms (p50 %.1f / %.1f), ratio %.2f; "
        "%d flood frames, %d errors %s\n",
        attempt, r.solo_p99_ms, r.flooded_p99_ms, r.solo_p50_ms, r.flooded_p50_ms, r.ratio,
        r.flood_frames, r.errors, r.first_error.c_str());
    EXPECT_EQ(r.errors, 0) << r.first_error;
    EXPECT_GT(r.flood_frames, 0);
    best = std::min(best, r.ratio);
  }
  EXPECT_LE(best, 2.0) << "the small-frame client's p99 under a flood was more than twice its "
                          "p99 alone in three runs";
}

class FrameQueueTest : public SharedFaceServerTest {
 protected:
  static void SetUpTestSuite() {
    StartSuiteServer([](server::Config& c) { c.frame_queue = 2; });
  }
};

TEST_F(FrameQueueTest, PastTheQueueBoundFramesAreShedAsOverloaded) {
  if (!Ready()) return;
  const std::string big = ReadFile(DemoDir() / "sample1.jpg");
  constexpr int kFrames = 16;
  auto stub = v1::Perception::NewStub(Channel(server_->port()));
  std::vector<grpc::Status> status(kFrames);
  std::vector<std::thread> senders;
  for (int i = 0; i < kFrames; ++i) {
    senders.emplace_back([&, i] {
      grpc::ClientContext ctx;
      SetDeadline(&ctx, 60);
      v1::FrameAnalysis a;
      status[i] = stub->AnalyzeFrame(&ctx, MakeFrame(Encoded(big), "queue-room", i), &a);
    });
  }
  for (auto& t : senders) t.join();
  int ok = 0, shed = 0;
  for (const grpc::Status& s : status) {
    if (s.ok()) {
      ++ok;
    } else {
      EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << s.error_message();
      EXPECT_THAT(s.error_message(), HasSubstr("replica is overloaded"));
      EXPECT_THAT(s.error_message(), HasSubstr("limits.frame_queue"));
      EXPECT_THAT(s.error_message(), HasSubstr("add replicas"));
      ++shed;
    }
  }
  EXPECT_GT(shed, 0) << "16 big frames at once on 2 workers and a queue of 2";
  EXPECT_GE(ok, 2);
  const std::string scrape = server_->metrics().Scrape();
  EXPECT_EQ(Series(scrape, "rubi_frames_shed_total"), shed);
  EXPECT_EQ(Series(scrape, "rubi_frame_queue_depth"), 0) << "the queue drained";
}

}  // namespace
}  // namespace rubi::testing
