// rubid SIGKILLed during durable sighting ingest (server/store/store.h,
// server/store/sighting_writer.h; docs/analytics.md), on both store
// backends (an SQLite file, and a real PostgreSQL the test starts): three
// clients stream AnalyzeFrame calls of a demo photo, each frame under its
// own camera id, while rubid is killed; this runs for two kill rounds on the
// same store. Then:
//   - rubid restarts on the store (it opens, migrations and all);
//   - every sighting of every acknowledged frame is there, with its camera;
//   - no frame is half-written: every camera id in the store holds exactly
//     as many sightings as the photo has faces (acknowledged or not - a
//     frame committed just before the kill must be whole too);
//   - ListActivities and the analytics queries answer on the restarted
//     daemon, and ListActivities counts those sightings.
// Skipped without the face-api weights (scripts/fetch-face-models.sh).
#include <atomic>
#include <map>
#include <mutex>
#include <thread>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "rubi/v1/analytics.grpc.pb.h"
#include "rubi/v1/classroom.grpc.pb.h"
#include "server/store/store.h"
#include "tests/server/face_test_util.h"
#include "tests/support/store_backends.h"

namespace rubi::testing {
namespace {

constexpr char kRoom[] = "kill-room";

struct Acked {
  std::string camera;
  std::vector<std::string> sighting_ids;
};

class SightingKillTest : public ::testing::TestWithParam<std::string> {
 protected:
  void SetUp() override {
    RUBI_SKIP_WITHOUT_FACE_MODELS();
    tmp_ = MakeTempDir("rubi_fault_kill_");
    auto options = FreshStoreOptions(GetParam(), "kill");
    ASSERT_TRUE(options.ok()) << options.status();
    store_ = *options;
    model_ = WriteTestModel(tmp_).string();
    photo_ = ReadFile(DemoDir() / "sample1.jpg");
  }
  void TearDown() override {
    if (!tmp_.empty()) fs::remove_all(tmp_);
  }

  void StartRubid(RubidProcess& p) {
    std::vector<std::string> flags = {
        "--model-dir",         model_,           "--faces", "true",        "--faceapi-dir",
        FaceApiDir().string(), "--face-workers", "2",       "--log-level", "warn"};
    for (const std::string& f : RubidStoreFlags(store_)) flags.push_back(f);
    p.Start(flags);
  }

  // Runs `clients` AnalyzeFrame loops until `min_acked` new frames were
  // answered, then SIGKILLs rubid with calls in flight.
  void IngestAndKill(RubidProcess& rubid, int round, size_t min_acked) {
    std::atomic<bool> stop{false};
    std::atomic<size_t> acked_now{0};
    std::vector<std::thread> clients;
    for (int c = 0; c < 3; ++c) {
      clients.emplace_back([&, c] {
        auto stub = v1::Perception::NewStub(Channel(rubid.port()));
        for (int n = 0; !stop; ++n) {
          const std::string camera = absl::StrCat("r", round, "-c", c, "-", n);
          v1::Frame f = MakeFrame(Encoded(photo_), kRoom, n);
          f.set_camera_id(camera);
          grpc::ClientContext ctx;
          SetDeadline(&ctx, 30);
          v1::FrameAnalysis a;
          grpc::Status s = stub->AnalyzeFrame(&ctx, f, &a);
          if (!s.ok()) return;  // the daemon is gone
          Acked ack{camera, {}};
          for (const auto& face : a.faces()) ack.sighting_ids.push_back(face.sighting_id());
          std::lock_guard<std::mutex> l(mu_);
          acked_.push_back(std::move(ack));
          ++acked_now;
        }
      });
    }
    auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
    while (acked_now < min_acked && std::chrono::steady_clock::now() < deadline) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    rubid.Signal(SIGKILL);
    stop = true;
    for (auto& t : clients) t.join();
    ASSERT_GE(acked_now.load(), min_acked) << "ingest too slow: " << rubid.Stderr();
    std::optional<int> st = rubid.WaitExit(std::chrono::seconds(10));
    ASSERT_TRUE(st && WIFSIGNALED(*st) && WTERMSIG(*st) == SIGKILL);
  }

  fs::path tmp_;
  server::StoreOptions store_;
  std::string model_, photo_;
  std::mutex mu_;
  std::vector<Acked> acked_;
};

INSTANTIATE_TEST_SUITE_P(Backends, SightingKillTest, ::testing::ValuesIn(StoreBackendsUnderTest()),
                         [](const auto& info) { return info.param; });

TEST_P(SightingKillTest, AcknowledgedFramesSurviveSigkillAndNoFrameIsHalfWritten) {
  // An activity, so the sightings are attributed and analytics can count them.
  {
    RubidProcess rubid;
    StartRubid(rubid);
    auto classroom = v1::Classroom::NewStub(Channel(rubid.port()));
    grpc::ClientContext ctx;
    v1::StartActivityRequest req;
    req.set_classroom_id(kRoom);
    req.set_robot_id("rubi-1");
    req.set_name("song");
    req.set_kind(v1::ACTIVITY_KIND_SONG);
    req.mutable_start_time()->set_seconds(absl::ToUnixSeconds(absl::Now()) - 60);
    v1::StartActivityResponse resp;
    grpc::Status s = classroom->StartActivity(&ctx, req, &resp);
    // The classroom is unknown until someone is enrolled or an activity exists.
    if (s.error_code() == grpc::StatusCode::NOT_FOUND) {
      auto people = v1::People::NewStub(Channel(rubid.port()));
      grpc::ClientContext ectx;
      SetDeadline(&ectx, 60);
      v1::EnrollPersonRequest enroll;
      enroll.set_classroom_id(kRoom);
      enroll.set_name("Ann");
      enroll.set_role(v1::ROLE_TODDLER);
      *enroll.add_images()->mutable_image() = Encoded(ReadFile(DemoDir() / "sample2.jpg"));
      v1::Person person;
      grpc::Status es = people->EnrollPerson(&ectx, enroll, &person);
      ASSERT_TRUE(es.ok()) << es.error_message();
      grpc::ClientContext ctx2;
      s = classroom->StartActivity(&ctx2, req, &resp);
    }
    ASSERT_TRUE(s.ok()) << s.error_message();
    IngestAndKill(rubid, 0, 6);
  }
  {
    RubidProcess rubid;
    StartRubid(rubid);  // the store opens after the kill
    IngestAndKill(rubid, 1, 6);
  }
  ASSERT_FALSE(acked_.empty());
  const size_t faces_per_frame = acked_.front().sighting_ids.size();
  ASSERT_GE(faces_per_frame, 1u);
  for (const Acked& a : acked_) ASSERT_EQ(a.sighting_ids.size(), faces_per_frame) << a.camera;

  // Restarted daemon: it serves, and its queries see the sightings.
  int64_t listed_sightings = 0;
  {
    RubidProcess rubid;
    StartRubid(rubid);
    auto channel = Channel(rubid.port());
    auto classroom = v1::Classroom::NewStub(channel);
    grpc::ClientContext ctx;
    v1::ListActivitiesRequest req;
    req.set_classroom_id(kRoom);
    v1::ListActivitiesResponse resp;
    grpc::Status s = classroom->ListActivities(&ctx, req, &resp);
    ASSERT_TRUE(s.ok()) << s.error_message();
    ASSERT_EQ(resp.activities_size(), 1);
    listed_sightings = static_cast<int64_t>(resp.activities(0).num_sightings());
    auto analytics = v1::Analytics::NewStub(channel);
    grpc::ClientContext actx;
    v1::GetActivityPreferencesRequest preq;
    preq.set_classroom_id(kRoom);
    v1::ActivityPreferences prefs;
    s = analytics->GetActivityPreferences(&actx, preq, &prefs);
    ASSERT_TRUE(s.ok()) << s.error_message();  // the activity is still open: not ranked yet
    grpc::ClientContext gctx;
    v1::GetRubiGramRequest greq;
    greq.set_classroom_id(kRoom);
    v1::RubiGram gram;
    s = analytics->GetRubiGram(&gctx, greq, &gram);
    ASSERT_TRUE(s.ok()) << s.error_message();
    rubid.Signal(SIGTERM);
    std::optional<int> st = rubid.WaitExit(std::chrono::seconds(20));
    ASSERT_TRUE(st && WIFEXITED(*st) && WEXITSTATUS(*st) == 0) << rubid.Stderr();
  }

  // The store itself, opened here.
  auto store = server::OpenStore(store_);
  ASSERT_TRUE(store.ok()) << store.status();
  for (const Acked& a : acked_) {
    for (const std::string& id : a.sighting_ids) {
      auto n = server::ParseSightingId(id, "sighting_id");
      ASSERT_TRUE(n.ok()) << n.status();
      auto rec = (*store)->GetSighting(*n);
      ASSERT_TRUE(rec.ok()) << "acknowledged sighting " << id << " of " << a.camera
                            << " lost: " << rec.status();
      EXPECT_EQ(rec->camera, a.camera);
    }
  }
  // Frames stored (acknowledged or not) and frames stored partially, read
  // from the database directly.
  auto stored_frames = QueryRawInt(store_, "SELECT COUNT(DISTINCT camera) FROM sightings");
  ASSERT_TRUE(stored_frames.ok()) << stored_frames.status();
  EXPECT_GE(*stored_frames, static_cast<int64_t>(acked_.size()));
  auto partial = QueryRawInt(
      store_, absl::StrCat("SELECT COUNT(*) FROM (SELECT camera FROM sightings GROUP BY camera "
                           "HAVING COUNT(*) <> ",
                           faces_per_frame, ") partial_frames"));
  ASSERT_TRUE(partial.ok()) << partial.status();
  EXPECT_EQ(*partial, 0) << "frames stored partially";
  const int64_t total = *stored_frames * static_cast<int64_t>(faces_per_frame);
  EXPECT_EQ(total, listed_sightings);
  auto counted = (*store)->CountSightings();
  ASSERT_TRUE(counted.ok());
  EXPECT_EQ(*counted, total);
  std::printf("%s: %zu frames acknowledged, %lld frames stored, %zu faces each\n",
              GetParam().c_str(), acked_.size(), static_cast<long long>(*stored_frames),
              faces_per_frame);
}

}  // namespace
}  // namespace rubi::testing
