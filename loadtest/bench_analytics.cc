// rubi-bench-analytics: the two speed goals of the analytics issue.
//
// --backend sqlite (default) or postgres: the embedded file, or a PostgreSQL
// database - the one --postgres-dsn names, or else a private PostgreSQL 15
// this program starts itself (tests/support/postgres_server.h) and stops.
//
// (1) GetRubiGram over --sightings sightings (default 1,000,000) of --people
//     children (28) in --activities ended activities (10,000), through a
//     real rubid exec'd on the store; goal <= 200 ms. The store is filled
//     through Store::AddSightings (the code rubid's Perception uses) in
//     large batches, activities through Store::StartActivity/EndActivity
//     (what the Classroom service calls).
// (2) Sustained durable ingest through Store::AddSightings (the group
//     commit rubid's Perception uses) on a fresh store (SQLite: WAL,
//     synchronous=FULL; PostgreSQL: synchronous_commit on), each call
//     returning once its rows committed: one writer with one sighting per
//     call (one single-face stream), --writers (8 and 16) concurrent writers
//     with one sighting per call (several robots; they share transactions),
//     and one writer with --batch sightings per call; goal >= 5,000
//     sightings/s. With --replicas 2 the writers are spread over two Store
//     instances on the same database (two rubid replicas' stores, each with
//     its own committer connection), as in a district deployment.
// Prints one line per figure; the store lives in --work-dir (default a temp
// folder, removed at the end unless --keep).
#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <thread>
#include <vector>

#include "CLI/CLI.hpp"
#include "absl/container/flat_hash_map.h"
#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "grpcpp/grpcpp.h"
#include "rubi/v1/analytics.grpc.pb.h"
#include "server/store/store.h"
#include "tests/support/postgres_server.h"
#include "tests/support/store_backends.h"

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

// Enrols `people` toddlers "child0".. in classroom "bench"; their ids in order.
absl::StatusOr<std::vector<int64_t>> AddChildren(rubi::server::Store& store, int people) {
  std::vector<int64_t> ids;
  for (int p = 0; p < people; ++p) {
    auto rec =
        store.AddPerson("bench", absl::StrCat("child", p), "toddler", "deep", {}, absl::Now());
    if (!rec.ok()) return rec.status();
    ids.push_back(rec->id);
  }
  return ids;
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
  std::vector<int> writers = {8, 16};
  double ingest_seconds = 5.0;
  bool keep = false;
  std::string backend = "sqlite";
  int replicas = 1;
  app.add_option("--backend", backend, "Store backend: sqlite | postgres (a private PostgreSQL 15)")
      ->check(CLI::IsMember({"sqlite", "postgres"}))
      ->capture_default_str();
  app.add_option("--replicas", replicas,
                 "Store instances the ingest writers are spread over (rubid replicas' stores; "
                 "postgres only)")
      ->check(CLI::Range(1, 4))
      ->capture_default_str();
  app.add_option("--rubid", rubid, "rubid binary (default: ../server/rubid next to this binary)");
  app.add_option("--work-dir", work_dir, "Where the stores go (default: a temp folder)");
  app.add_option("--sightings", sightings)->capture_default_str();
  app.add_option("--activities", activities)->capture_default_str();
  app.add_option("--people", people)->capture_default_str();
  app.add_option("--queries", queries, "GetRubiGram calls timed")->capture_default_str();
  app.add_option("--batch", batch, "Sightings per AddSightings call (batched ingest)")
      ->capture_default_str();
  app.add_option("--writers", writers,
                 "Concurrent writers (robots' streams) of the group-commit runs, e.g. 8,16")
      ->delimiter(',')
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
  if (backend == "sqlite" && replicas != 1) {
    return Fail(absl::InvalidArgumentError("--replicas > 1 needs --backend postgres"));
  }
  // A fresh, empty store named `tag`: a file in the work folder, or a new
  // database on a private PostgreSQL started on first use and stopped at
  // exit (tests/support/store_backends.h).
  auto fresh = [&](const std::string& tag) -> absl::StatusOr<rubi::server::StoreOptions> {
    if (backend == "postgres") return rubi::testing::FreshStoreOptions(backend, tag);
    rubi::server::StoreOptions o;
    o.sqlite_path = absl::StrCat(work_dir, "/", tag, ".db");
    return o;
  };
  if (backend == "postgres") {
    auto pg = rubi::testing::SharedPostgres();
    if (!pg.ok()) return Fail(pg.status());
    std::printf("PostgreSQL 15 on 127.0.0.1:%d (data in %s)\n", (*pg)->port(),
                (*pg)->dir().c_str());
  }

  // ---- (2) durable ingest, first: a fresh store, no big tables yet. Each
  // writer thread stands for one robot's stream: it sends a frame (1 or
  // --batch sightings) and waits until the store acknowledged it, i.e. until
  // the transaction holding it committed. Concurrent writers share
  // transactions (group commit); one writer cannot, since a stream has one
  // frame in flight.
  struct IngestRun {
    int writers, per_call;
  };
  std::vector<IngestRun> runs = {{1, 1}};
  for (int w : writers) runs.push_back({std::max(1, w), 1});
  runs.push_back({1, batch});
  for (IngestRun run : runs) {
    auto options = fresh(absl::StrCat("ingest_", run.writers, "x", run.per_call));
    if (!options.ok()) return Fail(options.status());
    std::vector<std::unique_ptr<rubi::server::Store>> stores;
    for (int r = 0; r < replicas; ++r) {
      auto store = rubi::server::OpenStore(*options);
      if (!store.ok()) return Fail(store.status());
      stores.push_back(*std::move(store));
    }
    auto enrolled = AddChildren(*stores[0], people);
    if (!enrolled.ok()) return Fail(enrolled.status());
    const std::vector<int64_t>& ids = *enrolled;
    auto batches = [&] {
      int64_t n = 0;
      for (const auto& st : stores) n += st->sighting_batches();
      return n;
    };
    const int64_t batches_before = batches();
    std::atomic<int64_t> total{0};
    std::atomic<bool> failed{false};
    const auto t0 = Clock::now();
    std::vector<std::thread> threads;
    for (int w = 0; w < run.writers; ++w) {
      threads.emplace_back([&, w] {
        std::mt19937 wrng(100 + w);
        int64_t n = 0;
        while (!failed && Seconds(t0, Clock::now()) < ingest_seconds) {
          std::vector<rubi::server::SightingRecord> rows;
          for (int k = 0; k < run.per_call; ++k, ++n) {
            rows.push_back(Sighting(ids[(n + w) % people], "",
                                    kT0 * 1000000 + (n * run.writers + w) * 1000, wrng));
            rows.back().robot = absl::StrCat("r", w);
          }
          auto added = stores[w % stores.size()]->AddSightings(rows);
          if (!added.ok()) {
            std::fprintf(stderr, "ingest: %s\n", added.status().ToString().c_str());
            failed = true;
          }
        }
        total += n;
      });
    }
    for (auto& t : threads) t.join();
    if (failed) return 1;
    const double secs = Seconds(t0, Clock::now());
    const int64_t txns = batches() - batches_before;
    std::printf(
        "ingest (%s, %d store instance(s)): %d writer(s) x %d sighting(s) per call: %lld "
        "sightings in %.2f s = %.0f /s (%lld transactions, %.1f sightings each)\n",
        backend.c_str(), replicas, run.writers, run.per_call, static_cast<long long>(total.load()),
        secs, total / secs, static_cast<long long>(txns),
        txns > 0 ? static_cast<double>(total) / txns : 0.0);
  }

  // ---- (1) fill the big store.
  auto big = fresh("rubigram");
  if (!big.ok()) return Fail(big.status());
  {
    auto store = rubi::server::OpenStore(*big);
    if (!store.ok()) return Fail(store.status());
    auto enrolled = AddChildren(**store, people);
    if (!enrolled.ok()) return Fail(enrolled.status());
    const std::vector<int64_t>& ids = *enrolled;
    // Activities of 60 s with 10 s gaps, like the scripted study, through
    // the Classroom service's store calls; spread over 50 robots so each
    // start's overlap check reads a robot's few hundred, not all.
    const auto f0 = Clock::now();
    for (int64_t a = 0; a < activities; ++a) {
      rubi::analytics::Activity act;
      act.classroom = "bench";
      act.robot = absl::StrCat("r", a % 50);
      act.name = absl::StrCat("Activity ", a % 8);
      act.kind = static_cast<rubi::analytics::ActivityKind>(1 + a % 3);
      act.start = absl::FromUnixSeconds(kT0 + a * 70);
      auto started = (*store)->StartActivity(act);
      if (!started.ok()) return Fail(started.status());
      auto n = rubi::server::ParseActivityId(started->id);
      if (!n.ok()) return Fail(n.status());
      auto ended = (*store)->EndActivity(*n, absl::FromUnixSeconds(kT0 + a * 70 + 60));
      if (!ended.ok()) return Fail(ended.status());
    }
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
    std::printf("filled %s: %lld sightings, %lld activities, %d people in %.1f s\n",
                (*store)->Describe().c_str(), static_cast<long long>(per_activity * activities),
                static_cast<long long>(activities), people, Seconds(f0, Clock::now()));
  }

  const std::string port_file = work_dir + "/port";
  fs::remove(port_file);
  pid_t pid = fork();
  if (pid == 0) {
    int log = open((work_dir + "/rubid.log").c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    dup2(log, 1);
    dup2(log, 2);
    // No object models: the bench needs analytics only.
    std::vector<std::string> args = {rubid,
                                     "--listen",
                                     "127.0.0.1:0",
                                     "--port-file",
                                     port_file,
                                     "--models-dir",
                                     work_dir + "/no-models",
                                     "--faces",
                                     "false",
                                     "--log-level",
                                     "warn"};
    if (backend == "sqlite") {
      args.insert(args.end(), {"--store", big->sqlite_path});
    } else {
      args.insert(args.end(), {"--store-backend", "postgres", "--postgres-dsn", big->postgres_dsn,
                               "--postgres-password-file", big->postgres_password_file});
    }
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
    // The whole store, then from the middle of an activity halfway through
    // (the range clips one activity: its presence is decided from the raw
    // sightings at the bound).
    const int64_t mid = (kT0 + (activities / 2) * 70 + 30) * 1000000;
    for (bool clipped : {false, true}) {
      std::vector<double> ms;
      const char* what =
          clipped ? "GetRubiGram over the second half" : "GetRubiGram over the store";
      for (int q = 0; q < queries + 1 && rc == 0; ++q) {
        rubi::v1::GetRubiGramRequest req;
        req.set_classroom_id("bench");
        if (clipped) {
          req.mutable_range()->mutable_start_time()->set_seconds(mid / 1000000);
          req.set_weighting(rubi::v1::RUBIGRAM_WEIGHTING_SECONDS);
        }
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
          std::printf("%s: %u intervals, %d nodes, %d edges; first call %.1f ms\n", what,
                      gram.total_intervals(), gram.nodes_size(), gram.edges_size(), t);
        } else {
          ms.push_back(t);
        }
      }
      if (!ms.empty()) {
        std::sort(ms.begin(), ms.end());
        std::printf("%s: median %.1f ms, max %.1f ms (%zu calls)\n", what, ms[ms.size() / 2],
                    ms.back(), ms.size());
      }
    }
  }
  if (pid > 0) {
    kill(pid, SIGTERM);
    waitpid(pid, nullptr, 0);
  }
  // The presence step alone, in-process on the same store: the aggregate
  // (what GetRubiGram reads) against the GROUP BY over the raw sightings
  // (what it read before the aggregate), in one run so the ratio is fair.
  if (rc == 0) {
    auto store = rubi::server::OpenStore(*big);
    if (!store.ok()) return Fail(store.status());
    for (const auto source :
         {rubi::server::PresenceSource::kAggregate, rubi::server::PresenceSource::kSightings}) {
      std::vector<double> ms;
      size_t pairs = 0;
      for (int q = 0; q < 5; ++q) {
        const auto t0 = Clock::now();
        auto presence = (*store)->Presence("bench", rubi::analytics::TimeRange{}, source);
        if (!presence.ok()) return Fail(presence.status());
        ms.push_back(Seconds(t0, Clock::now()) * 1000);
        pairs = presence->size();
      }
      std::sort(ms.begin(), ms.end());
      std::printf(
          "presence step in-process (%s), %s: %zu (activity, person) pairs, median %.1f "
          "ms (5 calls)\n",
          backend.c_str(),
          source == rubi::server::PresenceSource::kAggregate
              ? "sighting_presence aggregate"
              : "GROUP BY over the sightings (before)",
          pairs, ms[2]);
    }
  }
  if (!keep) fs::remove_all(work_dir);
  return rc;
}
