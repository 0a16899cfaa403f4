// Several rubid replicas on one PostgreSQL behind HAProxy (deploy/haproxy/
// haproxy.cfg, docs/deployment.md), everything started by the test on
// 127.0.0.1: a private PostgreSQL 15, two rubid processes, Debian's haproxy.
//
//   - The scripted Yale study streamed by rubi-robot-sim through the
//     balancer, one StreamFrames stream per activity so its streams and
//     activity calls spread over both replicas: the RubiGram and the
//     activity preferences read through either replica equal those of the
//     same session replayed into a single rubid on an SQLite file.
//   - An enrolment through replica A is recognised by replica B within the
//     documented time (store.identity_refresh_seconds, 1 s, plus a frame).
//   - 100 concurrent unary episodes through the balancer (the C++ client
//     sends the rubi-episode-id header; HAProxy's stick table routes each
//     episode to the replica that answered its StartEpisode) give the same
//     per-step results as the same episodes run directly on one replica.
//   - Killing one replica mid-run fails only the episodes it held, each with
//     NOT_FOUND "lost with its replica" (or UNAVAILABLE), and a new episode
//     works at once.
// The study needs ../shared (Yale faces) and the face-api weights, the
// enrolment case the weights; they skip without them.
#include <atomic>
#include <map>
#include <mutex>
#include <regex>
#include <thread>

#include "client/rubi_client.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "rubi/v1/analytics.grpc.pb.h"
#include "tests/server/face_test_util.h"
#include "tests/support/haproxy_server.h"
#include "tests/support/postgres_server.h"
#include "tests/support/store_backends.h"

namespace rubi::testing {
namespace {

using ::testing::AnyOf;
using ::testing::HasSubstr;

fs::path RobotSim() {
  return fs::path(RUBID_PATH).parent_path().parent_path() / "client/robot_sim/rubi-robot-sim";
}

std::string Address(int port) { return "127.0.0.1:" + std::to_string(port); }

// Two replicas on one fresh PostgreSQL database behind HAProxy.
class Cluster {
 public:
  // `faces`: run the face pipeline (needs the weights).
  void Start(const std::string& tag, bool faces) {
    auto store = FreshStoreOptions("postgres", tag);
    ASSERT_TRUE(store.ok()) << store.status();
    store_ = *store;
    tmp_ = MakeTempDir("rubi_replicas_");
    const std::string model = WriteTestModel(tmp_).string();
    for (auto& r : replicas_) {
      r = std::make_unique<RubidProcess>();
      std::vector<std::string> flags = {"--model-dir",      model,      "--log-level", "warn",
                                        "--max-clock-skew", "100000000"};
      if (faces) {
        flags.insert(flags.end(), {"--faces", "true", "--faceapi-dir", FaceApiDir().string(),
                                   "--face-detector", "ssd", "--face-workers", "1"});
      } else {
        flags.insert(flags.end(), {"--faces", "false"});
      }
      for (const std::string& f : RubidStoreFlags(store_)) flags.push_back(f);
      r->Start(flags);
      ASSERT_GT(r->port(), 0);
    }
    auto lb = HaproxyServer::Start(RUBI_SOURCE_DIR "/deploy/haproxy/haproxy.cfg",
                                   {Address(replicas_[0]->port()), Address(replicas_[1]->port())});
    ASSERT_TRUE(lb.ok()) << lb.status();
    lb_ = *std::move(lb);
    for (const char* server : {"r1", "r2"}) {
      absl::Status up = lb_->WaitForServerState(server, "UP", absl::Seconds(20));
      ASSERT_TRUE(up.ok()) << up << "\n" << lb_->Log();
    }
  }
  ~Cluster() {
    lb_.reset();
    for (auto& r : replicas_) r.reset();
    if (!tmp_.empty()) fs::remove_all(tmp_);
  }

  std::string lb_address() const { return lb_->address(); }
  RubidProcess& replica(int i) { return *replicas_[i]; }
  HaproxyServer& lb() { return *lb_; }

 private:
  server::StoreOptions store_;
  fs::path tmp_;
  std::unique_ptr<RubidProcess> replicas_[2];
  std::unique_ptr<HaproxyServer> lb_;
};

class ReplicasTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (PostgresTestsDisabled()) GTEST_SKIP() << "RUBI_SKIP_POSTGRES=1";
  }
};

// ---- the study through the balancer vs one SQLite rubid.

std::string RunCommandOrFail(const std::string& cmd) {
  CommandResult r = RunCommand(cmd);
  EXPECT_EQ(r.exit_code, 0) << cmd << "\n" << r.output;
  return r.output;
}

// Name-keyed views, so person ids (which may differ between stores) do not
// matter.
std::map<std::string, std::string> GramByName(const v1::RubiGram& g) {
  std::map<std::string, std::string> name_of, out;
  for (const auto& n : g.nodes()) {
    name_of[n.person_id()] = n.name();
    out["node " + n.name()] = absl::StrCat(n.intervals(), " ", n.p(), " ", n.seconds_with_rubi());
  }
  for (const auto& e : g.edges()) {
    std::string a = name_of[e.person_id_a()], b = name_of[e.person_id_b()];
    if (b < a) std::swap(a, b);
    out["edge " + a + "-" + b] = absl::StrCat(e.intervals_together(), " ", e.p_joint(), " ",
                                              e.chance_corrected(), " ", e.seconds_together());
  }
  out["totals"] = absl::StrCat(g.total_intervals(), " ", g.total_seconds());
  return out;
}

std::map<std::string, std::string> PreferencesByName(const v1::ActivityPreferences& p) {
  std::map<std::string, std::string> out;
  for (const auto& a : p.activities()) {
    out[a.name()] = absl::StrCat(a.trials(), " ", a.faces_seen(), " ", a.raw_count(), " ",
                                 a.normalized_count(), " ", a.rank_raw());
  }
  return out;
}

struct Reads {
  std::map<std::string, std::string> gram, prefs;
};

Reads ReadAnalytics(const std::string& target, const std::string& room) {
  auto analytics =
      v1::Analytics::NewStub(grpc::CreateChannel(target, grpc::InsecureChannelCredentials()));
  Reads r;
  v1::GetRubiGramRequest greq;
  greq.set_classroom_id(room);
  v1::RubiGram gram;
  grpc::ClientContext gctx;
  SetDeadline(&gctx, 30);
  grpc::Status s = analytics->GetRubiGram(&gctx, greq, &gram);
  EXPECT_TRUE(s.ok()) << target << ": " << s.error_message();
  r.gram = GramByName(gram);
  v1::GetActivityPreferencesRequest preq;
  preq.set_classroom_id(room);
  v1::ActivityPreferences prefs;
  grpc::ClientContext pctx;
  SetDeadline(&pctx, 30);
  s = analytics->GetActivityPreferences(&pctx, preq, &prefs);
  EXPECT_TRUE(s.ok()) << target << ": " << s.error_message();
  r.prefs = PreferencesByName(prefs);
  return r;
}

// Calls each replica served, from its /metrics.
double Served(RubidProcess& r, const std::string& method) {
  const std::string text = HttpGet(r.metrics_port(), "/metrics");
  const std::regex line("rubi_rpc_requests_total\\{[^}]*method=\"" + method +
                        "\"[^}]*\\} ([0-9.e+]+)");
  double total = 0;
  for (auto it = std::sregex_iterator(text.begin(), text.end(), line); it != std::sregex_iterator();
       ++it) {
    total += std::stod((*it)[1]);
  }
  return total;
}

TEST_F(ReplicasTest, StudyThroughTheBalancerEqualsASingleSqliteRubid) {
  RUBI_SKIP_WITHOUT_FACE_MODELS();
  const fs::path shared(RUBI_SHARED_DIR);
  if (!fs::exists(shared / "data/faces/yale")) {
    GTEST_SKIP() << "no Yale faces under " << shared << "/data/faces/yale";
  }
  ASSERT_TRUE(fs::exists(RobotSim())) << RobotSim() << " not built";
  Cluster cluster;
  cluster.Start("study", /*faces=*/true);
  if (HasFatalFailure()) return;
  const fs::path study = cluster.replica(0).dir() / "study";
  RunCommandOrFail(RobotSim().string() + " make-study --shared " + shared.string() + " --out " +
                   study.string() + " --seed 11 --children 8 --trials 2 --frames-per-child 1");
  const std::string script = (study / "session.yaml").string();
  const std::string room =
      nlohmann::json::parse(std::ifstream(study / "truth.json"))["classroom"].get<std::string>();
  ASSERT_FALSE(room.empty());

  // Enrol first, then let every replica's identity cache catch up (the
  // documented refresh), then replay: no frame may meet a stale classifier.
  RunCommandOrFail(RobotSim().string() + " --target " + cluster.lb_address() + " run --script " +
                   script + " --enroll-only");
  std::this_thread::sleep_for(std::chrono::milliseconds(2500));
  RunCommandOrFail(RobotSim().string() + " --target " + cluster.lb_address() + " run --script " +
                   script + " --speed 0 --stream-per-activity");
  // Both replicas did part of the work.
  for (int i = 0; i < 2; ++i) {
    EXPECT_GT(Served(cluster.replica(i), "StreamFrames"), 0) << "replica " << i;
    EXPECT_GT(Served(cluster.replica(i), "StartActivity"), 0) << "replica " << i;
  }

  // The same session into one rubid on an SQLite file.
  RubidProcess single;
  single.Start({"--model-dir", WriteTestModel(single.dir()).string(), "--log-level", "warn",
                "--max-clock-skew", "100000000", "--faces", "true", "--faceapi-dir",
                FaceApiDir().string(), "--face-detector", "ssd", "--face-workers", "1"});
  ASSERT_GT(single.port(), 0);
  RunCommandOrFail(RobotSim().string() + " --target " + Address(single.port()) + " run --script " +
                   script + " --speed 0");

  const Reads want = ReadAnalytics(Address(single.port()), room);
  ASSERT_FALSE(want.gram.empty());
  ASSERT_FALSE(want.prefs.empty());
  for (int i = 0; i < 2; ++i) {
    const Reads got = ReadAnalytics(Address(cluster.replica(i).port()), room);
    EXPECT_EQ(got.gram, want.gram) << "RubiGram through replica " << i;
    EXPECT_EQ(got.prefs, want.prefs) << "preferences through replica " << i;
  }
}

// ---- identity caches across replicas.

TEST_F(ReplicasTest, EnrolmentOnOneReplicaIsRecognisedByTheOtherWithinTheRefresh) {
  RUBI_SKIP_WITHOUT_FACE_MODELS();
  if (OrlImage(1, 1).empty()) GTEST_SKIP() << "no ORL faces under " << OrlDir();
  Cluster cluster;
  cluster.Start("enrol", /*faces=*/true);
  if (HasFatalFailure()) return;
  // ORL persons 3 and 4 enrolled from crops 1-5 through A; B is asked about
  // a later crop of person 3 that A recognises.
  auto frame = [](int crop) { return MakeFrame(Raw(InCanvas(OrlImage(3, crop))), "refresh-room"); };
  auto analyze = [&](int replica, int crop, v1::FrameAnalysis* a) {
    auto stub = v1::Perception::NewStub(Channel(cluster.replica(replica).port()));
    grpc::ClientContext ctx;
    SetDeadline(&ctx, 30);
    return stub->AnalyzeFrame(&ctx, frame(crop), a);
  };
  // B has the classroom cached (nobody enrolled: every face unknown).
  v1::FrameAnalysis before;
  grpc::Status first = analyze(1, 8, &before);
  ASSERT_TRUE(first.ok()) << first.error_message();
  ASSERT_GT(before.faces_size(), 0);
  for (const auto& f : before.faces()) EXPECT_FALSE(f.identity().known());

  auto people_a = v1::People::NewStub(Channel(cluster.replica(0).port()));
  v1::Person ann;
  for (int person : {3, 4}) {
    v1::EnrollPersonRequest enroll;
    enroll.set_classroom_id("refresh-room");
    enroll.set_name(absl::StrCat("orl-s", person));
    enroll.set_role(v1::ROLE_TODDLER);
    for (int i = 1; i <= 5; ++i) {
      v1::EnrollmentImage* img = enroll.add_images();
      *img->mutable_image() = Raw(OrlImage(person, i));
      img->set_is_face_crop(true);
    }
    v1::Person p;
    grpc::ClientContext ctx;
    SetDeadline(&ctx, 60);
    grpc::Status s = people_a->EnrollPerson(&ctx, enroll, &p);
    ASSERT_TRUE(s.ok()) << s.error_message();
    if (person == 3) ann = p;
  }
  const auto enrolled_at = std::chrono::steady_clock::now();
  // A crop replica A, which served the enrolments, recognises at once.
  int crop = 0;
  for (int i = 6; i <= 10 && crop == 0; ++i) {
    v1::FrameAnalysis a;
    ASSERT_TRUE(analyze(0, i, &a).ok());
    if (a.faces_size() == 1 && a.faces(0).identity().person_id() == ann.person_id()) crop = i;
  }
  ASSERT_NE(crop, 0) << "replica A recognises none of s3's crops 6-10";
  double seconds = -1;
  while (std::chrono::steady_clock::now() - enrolled_at < std::chrono::seconds(10)) {
    v1::FrameAnalysis a;
    ASSERT_TRUE(analyze(1, crop, &a).ok());
    if (a.faces_size() == 1 && a.faces(0).identity().person_id() == ann.person_id()) {
      seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - enrolled_at).count();
      break;
    }
  }
  ASSERT_GE(seconds, 0) << "replica B never recognised the person enrolled through A";
  // Documented: within store.identity_refresh_seconds (1 s) plus one frame.
  EXPECT_LT(seconds, 3.0);
  std::printf("enrolled on A, recognised on B after %.2f s\n", seconds);
}

// ---- episodes: affinity through the balancer, and a replica's death.

struct Step {
  std::string prediction, action;
  bool done = false;
  bool operator==(const Step&) const = default;
};

v1::StartEpisodeRequest EpisodeRequest(int i) {
  v1::StartEpisodeRequest req;
  req.set_arm(i % 2 ? v1::ARM_LEFT : v1::ARM_RIGHT);
  req.set_model("test");
  req.set_policy(i % 3 == 0 ? "random" : "sequential");
  req.set_max_steps(4);
  req.set_seed(static_cast<uint64_t>(100 + i));
  return req;
}

std::vector<float> EpisodeBelief(int i, int step) {
  std::vector<float> b = {0.2f, 0.3f, 0.5f};
  std::swap(b[static_cast<size_t>((i + step) % 3)], b[2]);
  return b;
}

// Runs episode `i` for `steps` observations; the per-step results, or the
// first error. `after_first` runs between the first and second step.
absl::StatusOr<std::vector<Step>> RunEpisode(client::RubiClient& c, int i, int steps,
                                             const std::function<void()>& after_first = {}) {
  auto started = c.StartEpisode(EpisodeRequest(i));
  if (!started.ok()) return started.status();
  std::vector<Step> out;
  double angle = started->first_action().target_angle();
  for (int s = 0; s < steps; ++s) {
    v1::ObserveRequest req;
    req.set_episode_id(started->episode_id());
    req.set_wrist_angle(angle);
    for (float p : EpisodeBelief(i, s)) req.mutable_belief()->add_probabilities(p);
    auto r = c.Observe(req);
    if (!r.ok()) return r.status();
    out.push_back({absl::StrCat(r->predicted_label(), " ", r->confidence()),
                   absl::StrCat(r->next_action().index(), " ", r->next_action().target_angle()),
                   r->done()});
    angle = r->next_action().target_angle();
    if (s == 0 && after_first) after_first();
    if (r->done()) break;
  }
  auto ended = c.EndEpisode(started->episode_id());
  if (!ended.ok()) return ended.status();
  return out;
}

client::ClientOptions Options(const std::string& target) {
  client::ClientOptions o;
  o.target = target;
  o.timeout = std::chrono::seconds(10);
  return o;
}

TEST_F(ReplicasTest, ConcurrentEpisodesStickToTheirReplicaAndDieOnlyWithIt) {
  Cluster cluster;
  cluster.Start("episodes", /*faces=*/false);
  if (HasFatalFailure()) return;
  constexpr int kEpisodes = 100, kSteps = 3;

  // Reference: every episode directly on replica 1.
  client::RubiClient direct(Options(Address(cluster.replica(0).port())));
  std::vector<std::vector<Step>> want(kEpisodes);
  for (int i = 0; i < kEpisodes; ++i) {
    auto r = RunEpisode(direct, i, kSteps);
    ASSERT_TRUE(r.ok()) << i << ": " << r.status();
    want[i] = *r;
  }

  // The same 100 at once through the balancer, 10 client threads on one
  // channel (HAProxy spreads the calls of one connection over the replicas).
  client::RubiClient through(Options(cluster.lb_address()));
  const double started_before[2] = {Served(cluster.replica(0), "StartEpisode"),
                                    Served(cluster.replica(1), "StartEpisode")};
  std::vector<absl::StatusOr<std::vector<Step>>> got(kEpisodes, absl::UnknownError("unset"));
  {
    std::vector<std::thread> threads;
    for (int t = 0; t < 10; ++t) {
      threads.emplace_back([&, t] {
        for (int i = t; i < kEpisodes; i += 10) got[i] = RunEpisode(through, i, kSteps);
      });
    }
    for (auto& th : threads) th.join();
  }
  for (int i = 0; i < kEpisodes; ++i) {
    ASSERT_TRUE(got[i].ok()) << "episode " << i << ": " << got[i].status();
    EXPECT_EQ(*got[i], want[i]) << "episode " << i;
  }
  // Both replicas held some of them.
  for (int r = 0; r < 2; ++r) {
    EXPECT_GT(Served(cluster.replica(r), "StartEpisode") - started_before[r], 10)
        << "replica " << r;
  }

  // Again, and replica 2 is SIGKILLed once every episode made its first step.
  std::atomic<int> first_steps{0};
  std::mutex kill_mu;
  bool killed = false;
  std::vector<absl::StatusOr<std::vector<Step>>> after(kEpisodes, absl::UnknownError("unset"));
  {
    std::vector<std::thread> threads;
    for (int t = 0; t < kEpisodes; ++t) {
      threads.emplace_back([&, t] {
        after[t] = RunEpisode(through, t, kSteps, [&] {
          ++first_steps;
          // Wait until all episodes are open, then one thread kills.
          auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
          while (first_steps < kEpisodes && std::chrono::steady_clock::now() < deadline) {
            std::this_thread::sleep_for(std::chrono::milliseconds(5));
          }
          std::lock_guard<std::mutex> l(kill_mu);
          if (!killed) {
            cluster.replica(1).Signal(SIGKILL);
            cluster.replica(1).WaitExit(std::chrono::seconds(10));
            killed = true;
          }
        });
      });
    }
    for (auto& th : threads) th.join();
  }
  ASSERT_TRUE(killed);
  int lost = 0, completed = 0;
  for (int i = 0; i < kEpisodes; ++i) {
    if (after[i].ok()) {
      ++completed;
      EXPECT_EQ(*after[i], want[i]) << "episode " << i;
      continue;
    }
    ++lost;
    const absl::Status& s = after[i].status();
    EXPECT_THAT(s.code(), AnyOf(absl::StatusCode::kNotFound, absl::StatusCode::kUnavailable))
        << i << ": " << s;
    if (s.code() == absl::StatusCode::kNotFound) {
      EXPECT_THAT(s.message(), HasSubstr("was lost with its replica")) << i;
    }
  }
  // Only the episodes replica 2 held were lost: about half, never all.
  EXPECT_GT(lost, 10);
  EXPECT_GT(completed, 10);
  std::printf("after the kill: %d episodes completed on replica 1, %d lost with replica 2\n",
              completed, lost);
  // A new episode works at once.
  auto fresh = RunEpisode(through, 7, kSteps);
  ASSERT_TRUE(fresh.ok()) << fresh.status();
  EXPECT_EQ(*fresh, want[7]);
}

}  // namespace
}  // namespace rubi::testing
