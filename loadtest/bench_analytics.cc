// rubi-bench-analytics: the two speed goals of the analytics issue.
//
// (1) GetRubiGram over --sightings sightings (default 1,000,000) of --people
//     children (28) in --activities ended activities (10,000), through a
//     real rubid exec'd on the store; goal <= 200 ms. The store is filled
//     through FaceStore::AddSightings (the code rubid's Perception uses) in
//     large batches, activities with the same INSERT the Classroom service
//     runs.
// (2) Sustained durable ingest through FaceStore::AddSightings on a fresh
//     file store (WAL, synchronous=FULL): one sighting per call (what one
//     single-face frame costs) and --batch sightings per call; goal >= 5,000
//     sightings/s.
// Prints one line per figure; the store lives in --work-dir (default a temp
// folder, removed at the end unless --keep).
#include <fcntl.h>
#include <signal.h>
#include <sqlite3.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <thread>
#include <vector>

#include "CLI/CLI.hpp"
#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "grpcpp/grpcpp.h"
#include "models/aor/object_model.h"
#include "models/aor/sim.h"
#include "rubi/v1/analytics.grpc.pb.h"
#include "server/face_store.h"
#include "server/sql_util.h"

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
constexpr int64_t kT0 = 1700000000;

double Seconds(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

rubi::server::SightingRecord Sighting(int64_t person, const std::string& activity, int64_t micros,
                                      std::mt19937& rng) {
  rubi::server::SightingRecord r;
  r.person_id = person;
  r.classroom = "bench";
  r.robot = "r1";
  r.camera = "cam";
  r.activity_id = activity;
  r.capture_time = absl::FromUnixMicros(micros);
  r.box = {10, 10, 64, 64};
  r.identity_confidence = 0.9f;
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  for (float& e : r.expressions) e = u(rng);
  r.pipeline = "deep";
  return r;
}

int Fail(const absl::Status& s) {
  std::fprintf(stderr, "rubi-bench-analytics: %s\n", s.ToString().c_str());
  return 1;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"GetRubiGram latency over a large store, and durable sighting ingest rate"};
  std::string rubid, work_dir;
  int64_t sightings = 1000000, activities = 10000;
  int people = 28, batch = 500, queries = 10;
  double ingest_seconds = 5.0;
  bool keep = false;
  app.add_option("--rubid", rubid, "rubid binary (default: ../server/rubid next to this binary)");
  app.add_option("--work-dir", work_dir, "Where the stores go (default: a temp folder)");
  app.add_option("--sightings", sightings)->capture_default_str();
  app.add_option("--activities", activities)->capture_default_str();
  app.add_option("--people", people)->capture_default_str();
  app.add_option("--queries", queries, "GetRubiGram calls timed")->capture_default_str();
  app.add_option("--batch", batch, "Sightings per AddSightings call (batched ingest)")
      ->capture_default_str();
  app.add_option("--ingest-seconds", ingest_seconds, "Duration of each ingest run")
      ->capture_default_str();
  app.add_flag("--keep", keep, "Keep the work folder");
  CLI11_PARSE(app, argc, argv);
  if (rubid.empty()) {
    rubid = (fs::canonical("/proc/self/exe").parent_path().parent_path() / "server/rubid").string();
  }
  if (work_dir.empty()) {
    work_dir =
        (fs::temp_directory_path() / absl::StrCat("rubi-bench-analytics-", getpid())).string();
  }
  fs::create_directories(work_dir);
  std::mt19937 rng(1);

  // ---- (2) durable ingest, first: a fresh store, no big tables yet.
  for (int per_call : {1, batch}) {
    const std::string path = work_dir + "/ingest-" + std::to_string(per_call) + ".db";
    auto store = rubi::server::FaceStore::Open(path);
    if (!store.ok()) return Fail(store.status());
    std::vector<int64_t> ids;
    for (int p = 0; p < people; ++p) {
      auto rec = (*store)->AddPerson("bench", absl::StrCat("child", p), "toddler", "deep", {},
                                     absl::Now());
      if (!rec.ok()) return Fail(rec.status());
      ids.push_back(rec->id);
    }
    int64_t n = 0;
    const auto t0 = Clock::now();
    while (Seconds(t0, Clock::now()) < ingest_seconds) {
      std::vector<rubi::server::SightingRecord> rows;
      for (int k = 0; k < per_call; ++k, ++n) {
        rows.push_back(Sighting(ids[n % people], "", kT0 * 1000000 + n * 1000, rng));
      }
      auto added = (*store)->AddSightings(rows);
      if (!added.ok()) return Fail(added.status());
    }
    const double secs = Seconds(t0, Clock::now());
    std::printf("ingest: %d sighting(s) per transaction: %lld sightings in %.2f s = %.0f /s\n",
                per_call, static_cast<long long>(n), secs, n / secs);
  }

  // ---- (1) fill the big store.
  const std::string path = work_dir + "/rubi.db";
  {
    auto store = rubi::server::FaceStore::Open(path);
    if (!store.ok()) return Fail(store.status());
    std::vector<int64_t> ids;
    for (int p = 0; p < people; ++p) {
      auto rec = (*store)->AddPerson("bench", absl::StrCat("child", p), "toddler", "deep", {},
                                     absl::Now());
      if (!rec.ok()) return Fail(rec.status());
      ids.push_back(rec->id);
    }
    // Activities of 60 s with 10 s gaps, like the scripted study.
    const auto f0 = Clock::now();
    absl::Status st = (*store)->WithDatabase([&](sqlite3* db) -> absl::Status {
      rubi::server::sql::Txn txn(db);
      for (int64_t a = 0; a < activities; ++a) {
        rubi::server::sql::Stmt ins(db,
                                    "INSERT INTO activities (classroom, robot, name, kind, "
                                    "start_time, end_time) VALUES (?1, ?2, ?3, ?4, ?5, ?6)");
        ins.Text(1, "bench");
        ins.Text(2, "r1");
        ins.Text(3, absl::StrCat("Activity ", a % 8));
        ins.Int(4, 1 + a % 3);
        ins.Int(5, (kT0 + a * 70) * 1000000);
        ins.Int(6, (kT0 + a * 70 + 60) * 1000000);
        if (ins.Step() != SQLITE_DONE) return ins.Error("inserting an activity");
      }
      if (!txn.Commit()) return absl::InternalError("commit of the activities failed");
      return absl::OkStatus();
    });
    if (!st.ok()) return Fail(st);
    const int64_t per_activity = sightings / activities;
    std::vector<rubi::server::SightingRecord> rows;
    for (int64_t a = 0; a < activities; ++a) {
      const std::string id = absl::StrCat("a_", a + 1);
      for (int64_t k = 0; k < per_activity; ++k) {
        // A few children per activity, as in a classroom: who comes varies.
        const int64_t person = ids[(a * 5 + k % 6) % people];
        rows.push_back(Sighting(person, id, (kT0 + a * 70 + k % 60) * 1000000, rng));
      }
      if (rows.size() >= 20000 || a + 1 == activities) {
        auto added = (*store)->AddSightings(rows);
        if (!added.ok()) return Fail(added.status());
        rows.clear();
      }
    }
    std::printf("filled %s: %lld sightings, %lld activities, %d people in %.1f s\n", path.c_str(),
                static_cast<long long>(per_activity * activities),
                static_cast<long long>(activities), people, Seconds(f0, Clock::now()));
  }

  // A tiny object model: rubid refuses to start without one.
  rubi::aor::SimOptions sim;
  sim.num_objects = 4;
  sim.train_tracks_per_arm = 1;
  sim.test_tracks_per_arm = 1;
  sim.fit_dirichlet = false;
  sim.model_name = "bench";
  auto world = rubi::aor::GenerateSimWorld(sim);
  if (!world.ok()) return Fail(world.status());
  auto model = rubi::aor::BuildSimModel(*world, sim);
  if (!model.ok()) return Fail(model.status());
  const std::string model_dir = work_dir + "/bench-model";
  if (auto s = rubi::aor::SaveObjectModel(*model, model_dir, "bench model\n"); !s.ok()) {
    return Fail(s);
  }

  const std::string port_file = work_dir + "/port";
  fs::remove(port_file);
  pid_t pid = fork();
  if (pid == 0) {
    int log = open((work_dir + "/rubid.log").c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    dup2(log, 1);
    dup2(log, 2);
    std::vector<std::string> args = {rubid,     "--listen",    "127.0.0.1:0", "--port-file",
                                     port_file, "--model-dir", model_dir,     "--store",
                                     path,      "--faces",     "false",       "--log-level",
                                     "warn"};
    std::vector<char*> argv_c;
    for (auto& a : args) argv_c.push_back(a.data());
    argv_c.push_back(nullptr);
    execv(argv_c[0], argv_c.data());
    _exit(127);
  }
  int port = 0;
  for (int i = 0; i < 600 && port == 0; ++i) {
    std::ifstream in(port_file);
    if (!(in >> port)) port = 0;
    if (port == 0) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  int rc = 0;
  if (port == 0) {
    std::fprintf(stderr, "rubid did not start; see %s/rubid.log\n", work_dir.c_str());
    rc = 1;
  } else {
    auto stub = rubi::v1::Analytics::NewStub(grpc::CreateChannel(
        "127.0.0.1:" + std::to_string(port), grpc::InsecureChannelCredentials()));
    std::vector<double> ms;
    for (int q = 0; q < queries + 1; ++q) {
      rubi::v1::GetRubiGramRequest req;
      req.set_classroom_id("bench");
      rubi::v1::RubiGram gram;
      grpc::ClientContext ctx;
      ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(120));
      const auto t0 = Clock::now();
      grpc::Status s = stub->GetRubiGram(&ctx, req, &gram);
      const double t = Seconds(t0, Clock::now()) * 1000;
      if (!s.ok()) {
        std::fprintf(stderr, "GetRubiGram: %s\n", s.error_message().c_str());
        rc = 1;
        break;
      }
      if (q == 0) {
        std::printf("GetRubiGram: %u intervals, %d nodes, %d edges; first call %.1f ms\n",
                    gram.total_intervals(), gram.nodes_size(), gram.edges_size(), t);
      } else {
        ms.push_back(t);
      }
    }
    if (!ms.empty()) {
      std::sort(ms.begin(), ms.end());
      std::printf("GetRubiGram over the store: median %.1f ms, max %.1f ms (%zu calls)\n",
                  ms[ms.size() / 2], ms.back(), ms.size());
    }
  }
  if (pid > 0) {
    kill(pid, SIGTERM);
    waitpid(pid, nullptr, 0);
  }
  if (!keep) fs::remove_all(work_dir);
  return rc;
}
