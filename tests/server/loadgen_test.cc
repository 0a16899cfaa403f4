// rubi-loadgen's engine (loadtest/loadgen.h) against a real rubid child on
// 127.0.0.1:0: a short mixed run where every call must succeed and the counts
// follow the open-loop schedule exactly, and runs with bad or under-privileged
// tokens whose refusals are counted by code and trip the error-ratio gate.
// The frames part runs when the face-api weights are installed (as the other
// face tests do); the rest always runs.
#include "loadtest/loadgen.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "loadtest/loadgen_frames.h"
#include "loadtest/loadgen_report.h"
#include "server/credential.h"
#include "tests/server/face_test_util.h"
#include "tests/server/rubid_test_util.h"

namespace rubi::testing {
namespace {

namespace lg = rubi::loadgen;

lg::Options BaseOptions(const RubidProcess& rubid) {
  lg::Options o;
  o.target = "127.0.0.1:" + std::to_string(rubid.port());
  o.metrics_target = "127.0.0.1:" + std::to_string(rubid.metrics_port());
  o.duration = std::chrono::seconds(2);
  o.drain = std::chrono::seconds(3);
  o.arrivals = lg::Arrivals::kFixed;  // exact counts below
  o.robots.count = 0;
  o.episodes.concurrent = 2;
  o.episodes.calls_per_second = 20;
  o.dashboard.qps = 5;
  return o;
}

void ExpectOrdered(const lg::LatencyHistogram& h, const std::string& what) {
  const int64_t p50 = h.Percentile(0.5), p90 = h.Percentile(0.9), p99 = h.Percentile(0.99),
                p999 = h.Percentile(0.999);
  EXPECT_GT(p50, 0) << what;
  EXPECT_LE(p50, p90) << what;
  EXPECT_LE(p90, p99) << what;
  EXPECT_LE(p99, p999) << what;
  EXPECT_LE(p999, h.max()) << what;
}

TEST(LoadgenTest, MixedTrafficAllSucceedsOnSchedule) {
  RubidProcess rubid;
  std::vector<std::string> flags = {"--model-dir", WriteTestModel(rubid.dir()).string(),
                                    "--log-level", "warn"};
  const bool faces = HaveFaceModels();
  if (faces) {
    flags.insert(flags.end(), {"--faces", "true", "--faceapi-dir", FaceApiDir().string(),
                               "--face-workers", "1", "--store", ":memory:"});
  } else {
    flags.insert(flags.end(), {"--faces", "false"});
  }
  ASSERT_NO_FATAL_FAILURE(rubid.Start(flags));

  lg::Options o = BaseOptions(rubid);
  if (faces) {
    o.robots.count = 1;
    o.robots.cameras = 2;  // two streams on the robot's connection, 2 frames/s each
    o.robots.fps = 2;
    o.robots.drop_policy = "wait";  // every frame analysed, however busy the machine
    auto frames = lg::LoadFrames((fs::path(RUBI_SHARED_DIR) / "data/faces/yale/png").string(), 3);
    lg::FrameSet set = frames.ok() ? *std::move(frames) : lg::SyntheticFrames(2, 1);
    o.frames = set.encoded;
    o.frames_source = set.source;
  } else {
    // Without the face models rubid cannot enrol anyone, so no classroom is known and the
    // analytics reads would be NOT_FOUND; ListPeople works regardless.
    o.dashboard.rpcs = {"ListPeople"};
  }
  auto report = lg::Run(o);
  ASSERT_TRUE(report.ok()) << report.status();
  SCOPED_TRACE(lg::FormatTable(*report, 0.01));

  std::vector<std::string> kinds = {"StartEpisode", "Observe", "EndEpisode"};
  if (faces) kinds.insert(kinds.begin(), "StreamFrames");
  kinds.insert(kinds.end(), o.dashboard.rpcs.begin(), o.dashboard.rpcs.end());
  ASSERT_EQ(report->kinds.size(), kinds.size());
  for (const auto& name : kinds) {
    const lg::KindStats* k = report->Find(name);
    ASSERT_NE(k, nullptr) << name;
    EXPECT_GT(k->sent, 0u) << name;
    EXPECT_EQ(k->ok, k->sent) << name;
    EXPECT_TRUE(k->errors.empty()) << name;
    EXPECT_EQ(k->dropped, 0u) << name;
    EXPECT_EQ(k->skipped, 0u) << name;
    ExpectOrdered(k->latency_ns, name + " latency");
    ExpectOrdered(k->service_ns, name + " service");
    // Per call, service time <= latency (sent at or after the scheduled time), so every
    // quantile is too.
    EXPECT_LE(k->service_ns.Percentile(0.5), k->latency_ns.Percentile(0.5)) << name;
    EXPECT_LE(k->service_ns.max(), k->latency_ns.max()) << name;
  }
  // The open-loop schedule, exactly: 5 reads/s at fixed times k/5 s for 2 s = 10, two of each
  // of the five reads in turn; 2 cameras x 2 frames/s for 2 s = 8.
  for (const auto& read : o.dashboard.rpcs) {
    EXPECT_EQ(report->Find(read)->sent, 10u / o.dashboard.rpcs.size()) << read;
  }
  if (faces) {
    EXPECT_EQ(report->Find("StreamFrames")->sent, 8u);
  }
  // Two chains at 20 calls/s for 2 s schedule 80 calls; an end-of-window EndEpisode per chain
  // may follow. None is added by a slow answer (a few may be lost to a very slow one).
  const uint64_t chain_calls = report->Find("StartEpisode")->sent + report->Find("Observe")->sent +
                               report->Find("EndEpisode")->sent;
  EXPECT_LE(chain_calls, 82u);
  EXPECT_GE(chain_calls, 70u);
  EXPECT_GT(report->Find("Observe")->sent, report->Find("StartEpisode")->sent);
  EXPECT_TRUE(lg::GatePasses(*report, 0.01));
  EXPECT_EQ(report->ErrorRatio(), 0.0);

  // rubid saw what we counted.
  ASSERT_TRUE(report->server.scraped) << report->server.error;
  EXPECT_EQ(report->server.requests["Observe"]["OK"],
            static_cast<double>(report->Find("Observe")->ok));
  EXPECT_EQ(report->server.requests["StartEpisode"]["OK"],
            static_cast<double>(report->Find("StartEpisode")->ok));
  if (faces) {
    EXPECT_EQ(report->server.counters["rubi_frames_total{outcome=\"ok\"}"], 8.0);
  }

  // The JSON report parses back with the keys scripts read.
  const auto parsed = nlohmann::json::parse(lg::ToJson(*report, 0.01).dump());
  for (const char* key : {"target", "duration_s", "kinds", "totals", "gate", "generator_lag_ms",
                          "server", "notes", "frames_source"}) {
    EXPECT_TRUE(parsed.contains(key)) << key;
  }
  EXPECT_EQ(parsed["gate"]["passed"], true);
  EXPECT_EQ(parsed["kinds"].size(), kinds.size());
  for (const auto& k : parsed["kinds"]) {
    for (const char* key : {"p50", "p90", "p99", "p99_9", "max"}) {
      EXPECT_GT(k["latency_ms"][key].get<double>(), 0.0) << k["kind"] << " " << key;
    }
    EXPECT_EQ(k["sent"], k["ok"]) << k["kind"];
  }
}

TEST(LoadgenTest, RefusedCredentialsAreCountedByCodeAndTripTheGate) {
  RubidProcess rubid;
  const std::string robot_token = "robot-token-for-loadgen-test-0123456789";
  const std::string teacher_token = "teacher-token-for-loadgen-test-0123456789";
  const fs::path creds = rubid.dir() / "credentials.yaml";
  {
    std::ofstream out(creds);
    out << server::CredentialEntryYaml("robot-1", server::Role::kRobot,
                                       server::HashToken(robot_token))
        << "\n"
        << server::CredentialEntryYaml("ms-lee", server::Role::kTeacher,
                                       server::HashToken(teacher_token))
        << "\n";
  }
  ASSERT_NO_FATAL_FAILURE(
      rubid.Start({"--model-dir", WriteTestModel(rubid.dir()).string(), "--faces", "false",
                   "--log-level", "error", "--credentials-file", creds.string()}));
  lg::Options o = BaseOptions(rubid);
  o.duration = std::chrono::seconds(1);
  o.episodes.concurrent = 1;
  o.episodes.calls_per_second = 10;
  o.dashboard.qps = 2;
  o.dashboard.rpcs = {"ListPeople"};  // rubid runs without faces: no classroom is known

  // An unknown token: every call UNAUTHENTICATED, setup included (a note, not an abort).
  o.token = "no-such-token";
  auto bad = lg::Run(o);
  ASSERT_TRUE(bad.ok()) << bad.status();
  SCOPED_TRACE(lg::FormatTable(*bad, 0.01));
  // A chain whose StartEpisode fails retries StartEpisode at its next time: 10/s for 1 s.
  EXPECT_GE(bad->Find("StartEpisode")->sent, 8u);
  EXPECT_LE(bad->Find("StartEpisode")->sent, 10u);
  EXPECT_EQ(bad->Find("Observe")->sent, 0u);
  for (const char* kind : {"StartEpisode", "ListPeople"}) {
    const lg::KindStats* k = bad->Find(kind);
    EXPECT_GT(k->sent, 0u) << kind;
    EXPECT_EQ(k->ok, 0u) << kind;
    EXPECT_EQ(k->errors.size(), 1u) << kind;
    EXPECT_EQ(k->errors.count("UNAUTHENTICATED") ? k->errors.at("UNAUTHENTICATED") : 0, k->sent)
        << kind;
  }
  EXPECT_EQ(bad->ErrorRatio(), 1.0);
  EXPECT_FALSE(lg::GatePasses(*bad, 0.01));
  ASSERT_FALSE(bad->notes.empty());
  EXPECT_NE(bad->notes[0].find("GetModelInfo failed (UNAUTHENTICATED"), std::string::npos)
      << bad->notes[0];
  EXPECT_GT(bad->server.counters["rubi_auth_denied_total{reason=\"unknown_token\"}"], 0.0);

  // The robot's token: episodes pass, the dashboard's reads are PERMISSION_DENIED.
  o.token = robot_token;
  auto robot = lg::Run(o);
  ASSERT_TRUE(robot.ok()) << robot.status();
  SCOPED_TRACE(lg::FormatTable(*robot, 0.01));
  for (const char* kind : {"StartEpisode", "Observe", "EndEpisode"}) {
    EXPECT_EQ(robot->Find(kind)->ok, robot->Find(kind)->sent) << kind;
  }
  const lg::KindStats* people = robot->Find("ListPeople");
  EXPECT_EQ(people->sent, 2u);  // 2/s for 1 s
  EXPECT_EQ(people->errors.at("PERMISSION_DENIED"), people->sent);
  EXPECT_GT(robot->ErrorRatio(), 0.01);
  EXPECT_FALSE(lg::GatePasses(*robot, 0.01));

  // With the teacher's token for the dashboard, everything passes.
  o.dashboard_token = teacher_token;
  auto both = lg::Run(o);
  ASSERT_TRUE(both.ok()) << both.status();
  SCOPED_TRACE(lg::FormatTable(*both, 0.01));
  EXPECT_EQ(both->total_errors(), 0u);
  EXPECT_TRUE(lg::GatePasses(*both, 0.01));
}

TEST(LoadgenTest, RefusesARemoteTargetBeforeSendingAnything) {
  lg::Options o;
  o.robots.count = 0;
  o.target = "192.0.2.10:50051";  // TEST-NET-1; never dialled
  auto report = lg::Run(o);
  EXPECT_EQ(report.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(report.status().message().find("--allow-remote"), std::string::npos);
}

}  // namespace
}  // namespace rubi::testing
