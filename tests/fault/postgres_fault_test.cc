// rubid on PostgreSQL when the database misbehaves (server/store/store.h,
// docs/deployment.md), against a real PostgreSQL 15 the test starts:
//   - unreachable at start (nothing listens on the port): rubid exits 1 with
//     a message naming host, port and the cause;
//   - a wrong password: rubid exits 1 naming host, port, user and the cause,
//     and the password appears nowhere in its output;
//   - PostgreSQL restarted under load: frames in flight fail with
//     UNAVAILABLE (nothing else), every acknowledged frame's sightings are in
//     the database afterwards, and rubid serves again by itself (its pool and
//     its committer reconnect) without being restarted.
// The restart case needs the face-api weights (a frame must have faces to
// reach the store); it skips without them.
#include <atomic>
#include <map>
#include <mutex>
#include <thread>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "rubi/v1/classroom.grpc.pb.h"
#include "server/store/store.h"
#include "tests/server/face_test_util.h"
#include "tests/support/postgres_server.h"
#include "tests/support/process_util.h"
#include "tests/support/store_backends.h"

namespace rubi::testing {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

class PostgresFaultTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (PostgresTestsDisabled()) GTEST_SKIP() << "RUBI_SKIP_POSTGRES=1";
    tmp_ = MakeTempDir("rubi_fault_pg_");
    model_ = WriteTestModel(tmp_).string();
  }
  void TearDown() override {
    if (!tmp_.empty()) fs::remove_all(tmp_);
  }

  // Runs rubid to its exit (it must not come up); returns the exit status.
  std::optional<int> RunToExit(RubidProcess& rubid, const std::vector<std::string>& store_flags) {
    std::vector<std::string> args = {"--listen",    "127.0.0.1:0", "--metrics-listen", "",
                                     "--model-dir", model_,        "--faces",          "false"};
    args.insert(args.end(), store_flags.begin(), store_flags.end());
    rubid.Spawn(args);
    return rubid.WaitExit(std::chrono::seconds(30));
  }

  fs::path tmp_;
  std::string model_;
};

TEST_F(PostgresFaultTest, UnreachableAtStartExitsOneNamingHostPortAndCause) {
  auto free_port = PickFreeLoopbackPort();
  ASSERT_TRUE(free_port.ok()) << free_port.status();
  const int port = *free_port;  // nothing listens there
  RubidProcess rubid;
  auto st = RunToExit(rubid, {"--store-backend", "postgres", "--postgres-dsn",
                              absl::StrCat("host=127.0.0.1 port=", port,
                                           " dbname=rubi user=rubi connect_timeout=3")});
  ASSERT_TRUE(st.has_value()) << "rubid did not exit: " << rubid.Stderr();
  ASSERT_TRUE(WIFEXITED(*st));
  EXPECT_EQ(WEXITSTATUS(*st), 1) << rubid.Stderr();
  EXPECT_THAT(rubid.Stderr(), HasSubstr(absl::StrCat("127.0.0.1:", port)));
  EXPECT_THAT(rubid.Stderr(), HasSubstr("refused"));
}

TEST_F(PostgresFaultTest, WrongPasswordExitsOneAndNeverPrintsThePassword) {
  auto pg = SharedPostgres();
  ASSERT_TRUE(pg.ok()) << pg.status();
  ASSERT_TRUE((*pg)->CreateDatabase("wrong_password").ok());
  const fs::path password_file = tmp_ / "password";
  const std::string secret = "not-the-Password-7f3a";
  {
    std::ofstream out(password_file);
    out << secret << "\n";
  }
  RubidProcess rubid;
  auto st = RunToExit(
      rubid, {"--store-backend", "postgres", "--postgres-dsn", (*pg)->dsn("wrong_password"),
              "--postgres-password-file", password_file.string()});
  ASSERT_TRUE(st.has_value()) << "rubid did not exit: " << rubid.Stderr();
  ASSERT_TRUE(WIFEXITED(*st));
  EXPECT_EQ(WEXITSTATUS(*st), 1) << rubid.Stderr();
  const std::string err = rubid.Stderr();
  EXPECT_THAT(err, HasSubstr(absl::StrCat("127.0.0.1:", (*pg)->port())));
  EXPECT_THAT(err, HasSubstr("password authentication failed"));
  EXPECT_THAT(err, Not(HasSubstr(secret)));
}

struct Outcome {
  std::string camera;
  grpc::StatusCode code = grpc::StatusCode::OK;
  std::string message;
  std::vector<std::string> sighting_ids;
};

TEST_F(PostgresFaultTest, RestartUnderLoadFailsInFlightFramesUnavailableAndLosesNothingAcked) {
  RUBI_SKIP_WITHOUT_FACE_MODELS();
  auto pg = SharedPostgres();
  ASSERT_TRUE(pg.ok()) << pg.status();
  auto store = FreshStoreOptions("postgres", "restart");
  ASSERT_TRUE(store.ok()) << store.status();
  RubidProcess rubid;
  std::vector<std::string> flags = {
      "--model-dir",    model_, "--faces",     "true", "--faceapi-dir",    FaceApiDir().string(),
      "--face-workers", "2",    "--log-level", "warn", "--max-clock-skew", "100000000"};
  for (const std::string& f : RubidStoreFlags(*store)) flags.push_back(f);
  rubid.Start(flags);
  ASSERT_GT(rubid.port(), 0);
  const std::string photo = ReadFile(DemoDir() / "sample1.jpg");

  std::mutex mu;
  std::vector<Outcome> outcomes;
  std::atomic<bool> stop{false};
  std::atomic<int> ok_after_restart{0};
  std::atomic<bool> restarted{false};
  std::vector<std::thread> clients;
  for (int c = 0; c < 3; ++c) {
    clients.emplace_back([&, c] {
      auto stub = v1::Perception::NewStub(Channel(rubid.port()));
      for (int n = 0; !stop && n < 2000; ++n) {
        Outcome o;
        o.camera = absl::StrCat("c", c, "-", n);
        v1::Frame f = MakeFrame(Encoded(photo), "pg-room", n);
        f.set_camera_id(o.camera);
        grpc::ClientContext ctx;
        SetDeadline(&ctx, 30);
        v1::FrameAnalysis a;
        grpc::Status s = stub->AnalyzeFrame(&ctx, f, &a);
        o.code = s.error_code();
        o.message = s.error_message();
        for (const auto& face : a.faces()) o.sighting_ids.push_back(face.sighting_id());
        if (s.ok() && restarted) ++ok_after_restart;
        std::lock_guard<std::mutex> l(mu);
        outcomes.push_back(std::move(o));
      }
    });
  }
  auto acked = [&] {
    std::lock_guard<std::mutex> l(mu);
    size_t n = 0;
    for (const auto& o : outcomes) n += o.code == grpc::StatusCode::OK;
    return n;
  };
  auto wait_for = [&](auto pred, int seconds) {
    auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(seconds);
    while (!pred() && std::chrono::steady_clock::now() < deadline) {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return pred();
  };
  ASSERT_TRUE(wait_for([&] { return acked() >= 6; }, 120)) << rubid.Stderr();
  ASSERT_TRUE((*pg)->Restart().ok());
  restarted = true;
  // rubid was not restarted: it must serve again by itself.
  const bool recovered = wait_for([&] { return ok_after_restart >= 6; }, 60);
  stop = true;
  for (auto& t : clients) t.join();
  ASSERT_TRUE(recovered) << "no frame succeeded after PostgreSQL restarted: " << rubid.Stderr();

  size_t failed = 0;
  for (const Outcome& o : outcomes) {
    if (o.code == grpc::StatusCode::OK) continue;
    ++failed;
    EXPECT_EQ(o.code, grpc::StatusCode::UNAVAILABLE) << o.camera << ": " << o.message;
  }
  // Every acknowledged sighting is in the database, with its frame's camera.
  auto reopened = server::OpenStore(*store);
  ASSERT_TRUE(reopened.ok()) << reopened.status();
  size_t checked = 0;
  for (const Outcome& o : outcomes) {
    if (o.code != grpc::StatusCode::OK) continue;
    ASSERT_FALSE(o.sighting_ids.empty()) << o.camera;
    for (const std::string& id : o.sighting_ids) {
      auto n = server::ParseSightingId(id, "sighting_id");
      ASSERT_TRUE(n.ok());
      auto rec = (*reopened)->GetSighting(*n);
      ASSERT_TRUE(rec.ok()) << "acknowledged sighting " << id << " lost: " << rec.status();
      EXPECT_EQ(rec->camera, o.camera);
      ++checked;
    }
  }
  std::printf(
      "%zu frames, %zu failed during the restart (all UNAVAILABLE), %zu acknowledged "
      "sightings present\n",
      outcomes.size(), failed, checked);
}

}  // namespace
}  // namespace rubi::testing
