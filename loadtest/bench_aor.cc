// rubi-bench-aor: how far rubid's Observe is from the gRPC floor on this
// machine, measured in one run so the ratios are fair (load on a shared
// machine shifts both sides alike).
//
// Cells: {unary, stream} x {1, 8, 64} concurrent callers; in each, slices of
// echo and rubid alternate (so background load hits both alike): (a) a bare echo service (callback
// API, Observe-shaped messages: 136 floats in, 150 out) and (b) a real rubid serving a 136-label
// simulated model. Both servers are child processes of the bench (the echo is this binary re-exec'd
// with --serve-echo), so they pay the same process and wake-up costs. Callers are threads with the
// synchronous API, spread over a few channels. rubid episodes use policy "random" and max_steps
// 1000 without non-repeated visits; a finished episode is ended and a new one started inside the
// cell's wall time (its Start/End are not in the latency samples, but their time is in the
// throughput). Then: rubid's RSS before and after opening 10,000 idle episodes.
#include <fcntl.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "CLI/CLI.hpp"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "grpcpp/grpcpp.h"
#include "loadtest/echo_floor.h"
#include "models/aor/object_model.h"
#include "models/aor/sim.h"
#include "rubi/v1/active_recognition.grpc.pb.h"

namespace {

using Clock = std::chrono::steady_clock;
namespace v1 = rubi::v1;
namespace bench = rubi::bench;

constexpr int kLabels = 136;
using rubi::bench::kEchoReplyFloats;
using rubi::bench::Record;
const char kModelName[] = "bench136";

// ---- measurement ----------------------------------------------------------

struct CellResult {
  double calls_per_s = 0, p50_ms = 0, p99_ms = 0;
  long errors = 0;
};

// Latency samples and counts of one server over all its slices of a cell.
struct Samples {
  std::vector<double> ms;
  double seconds = 0;
  long errors = 0;

  CellResult Summarise() {
    CellResult r;
    r.errors = errors;
    if (ms.empty() || seconds <= 0) return r;
    std::sort(ms.begin(), ms.end());
    r.calls_per_s = ms.size() / seconds;
    r.p50_ms = ms[ms.size() / 2];
    r.p99_ms = ms[std::min(ms.size() - 1, ms.size() * 99 / 100)];
    return r;
  }
};

// Runs `callers` threads of `body(thread, stop, record)` for warm-up +
// duration and appends the measured round trips to `out`. body calls
// record(latency) after each round trip and returns when `stop` is set.
void RunSlice(int callers, double warmup_s, double seconds,
              const std::function<long(int, const std::atomic<bool>&, const Record&)>& body,
              Samples* out) {
  std::atomic<bool> stop{false};
  const Clock::time_point t_measure = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                                         std::chrono::duration<double>(warmup_s));
  const Clock::time_point t_end = t_measure + std::chrono::duration_cast<Clock::duration>(
                                                  std::chrono::duration<double>(seconds));
  std::vector<std::vector<double>> samples(callers);
  std::vector<long> errors(callers, 0);
  std::vector<std::thread> threads;
  for (int i = 0; i < callers; ++i) {
    threads.emplace_back([&, i] {
      samples[i].reserve(1 << 16);
      Record rec = [&, i](Clock::duration d) {
        const Clock::time_point now = Clock::now();
        if (now >= t_measure && now < t_end) {
          samples[i].push_back(std::chrono::duration<double, std::milli>(d).count());
        }
      };
      errors[i] = body(i, stop, rec);
    });
  }
  std::this_thread::sleep_until(t_end);
  stop = true;
  for (auto& t : threads) t.join();
  for (int i = 0; i < callers; ++i) {
    out->ms.insert(out->ms.end(), samples[i].begin(), samples[i].end());
    out->errors += errors[i];
  }
  out->seconds += seconds;
}

std::vector<std::shared_ptr<grpc::Channel>> MakeChannels(const std::string& target, int n) {
  std::vector<std::shared_ptr<grpc::Channel>> out;
  for (int i = 0; i < n; ++i) {
    grpc::ChannelArguments args;
    // Distinct channels must not share one TCP connection.
    args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
    args.SetInt("rubi.bench.channel", i);
    args.SetMaxReceiveMessageSize(16 << 20);
    auto ch = grpc::CreateCustomChannel(target, grpc::InsecureChannelCredentials(), args);
    ch->WaitForConnected(std::chrono::system_clock::now() + std::chrono::seconds(5));
    out.push_back(ch);
  }
  return out;
}

void SetDeadline(grpc::ClientContext* ctx, int seconds = 10) {
  ctx->set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(seconds));
}

std::vector<std::vector<float>> MakeBeliefs() {
  std::mt19937 rng(7);
  std::gamma_distribution<float> g(0.3f, 1.0f);
  std::vector<std::vector<float>> out(16, std::vector<float>(kLabels));
  for (auto& b : out) {
    float s = 0;
    for (float& v : b) s += v = g(rng) + 1e-6f;
    for (float& v : b) v /= s;
  }
  return out;
}

// ---- callers ----------------------------------------------------------------

v1::StartEpisodeRequest BenchStart(uint64_t seed) {
  v1::StartEpisodeRequest s;
  s.set_model(kModelName);
  s.set_policy("random");
  s.set_arm(v1::ARM_RIGHT);
  s.set_max_steps(1000);
  s.set_non_repeated_visits(false);
  s.set_seed(seed);
  return s;
}

long RubidUnary(v1::ActiveRecognition::Stub* stub, int thread, const std::atomic<bool>& stop,
                const Record& rec, const std::vector<std::vector<float>>& beliefs) {
  long errors = 0;
  uint64_t seed = thread * 1000003ull;
  while (!stop) {
    v1::StartEpisodeResponse started;
    {
      grpc::ClientContext ctx;
      SetDeadline(&ctx);
      if (!stub->StartEpisode(&ctx, BenchStart(++seed), &started).ok()) {
        ++errors;
        continue;
      }
    }
    v1::ObserveRequest req;
    req.set_episode_id(started.episode_id());
    double angle = 1.5;
    bool done = false;
    for (uint32_t step = 1; !stop && !done; ++step) {
      const auto& b = beliefs[step % beliefs.size()];
      req.set_wrist_angle(angle);
      req.set_step(step);
      req.mutable_belief()->mutable_probabilities()->Assign(b.begin(), b.end());
      v1::ObserveResponse resp;
      grpc::ClientContext ctx;
      SetDeadline(&ctx);
      const Clock::time_point t0 = Clock::now();
      grpc::Status s = stub->Observe(&ctx, req, &resp);
      if (!s.ok()) {
        ++errors;
        break;
      }
      rec(Clock::now() - t0);
      done = resp.done();
      if (resp.has_next_action()) angle = resp.next_action().target_angle();
    }
    grpc::ClientContext ctx;
    SetDeadline(&ctx);
    v1::EndEpisodeRequest end;
    end.set_episode_id(started.episode_id());
    v1::EndEpisodeResponse ended;
    stub->EndEpisode(&ctx, end, &ended);  // NOT_FOUND after an error is fine
  }
  return errors;
}

long RubidStream(v1::ActiveRecognition::Stub* stub, int thread, const std::atomic<bool>& stop,
                 const Record& rec, const std::vector<std::vector<float>>& beliefs) {
  long errors = 0;
  uint64_t seed = thread * 1000003ull + 500000;
  while (!stop) {
    grpc::ClientContext ctx;
    SetDeadline(&ctx, 3600);
    auto stream = stub->StreamEpisode(&ctx);
    v1::EpisodeStreamRequest msg;
    *msg.mutable_start() = BenchStart(++seed);
    v1::EpisodeStreamResponse resp;
    if (!stream->Write(msg) || !stream->Read(&resp) || !resp.has_started()) {
      ++errors;
      stream->Finish();
      continue;
    }
    double angle = 1.5;
    bool done = false;
    for (uint32_t step = 1; !stop && !done; ++step) {
      const auto& b = beliefs[step % beliefs.size()];
      v1::ObserveRequest* req = msg.mutable_observe();
      req->set_wrist_angle(angle);
      req->set_step(step);
      req->mutable_belief()->mutable_probabilities()->Assign(b.begin(), b.end());
      const Clock::time_point t0 = Clock::now();
      if (!stream->Write(msg) || !stream->Read(&resp) || !resp.has_observed()) {
        ++errors;
        break;
      }
      rec(Clock::now() - t0);
      done = resp.observed().done();
      if (resp.observed().has_next_action()) angle = resp.observed().next_action().target_angle();
    }
    stream->WritesDone();
    while (stream->Read(&resp)) {
    }
    if (!stream->Finish().ok()) ++errors;
  }
  return errors;
}

// ---- rubid as a child process ------------------------------------------------

long ReadRssKb(pid_t pid) {
  std::ifstream in(absl::StrCat("/proc/", pid, "/status"));
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("VmRSS:", 0) == 0) return std::stol(line.substr(6));
  }
  return -1;
}

pid_t SpawnChild(const std::string& binary, const std::vector<std::string>& args) {
  pid_t pid = fork();
  if (pid == 0) {
    prctl(PR_SET_PDEATHSIG, SIGTERM);  // never outlive the bench
    std::vector<char*> argv;
    argv.push_back(const_cast<char*>(binary.c_str()));
    for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    execv(binary.c_str(), argv.data());
    std::perror("execv");
    _exit(127);
  }
  return pid;
}

std::string Fmt(double v, const char* f = "%.0f") { return absl::StrFormat(f, v); }

// Waits up to 10 s for a child to write its port file; "" on failure.
std::string WaitForPortFile(const std::string& port_file, pid_t pid, const char* what) {
  std::string port;
  for (int i = 0; i < 200 && port.empty(); ++i) {
    std::ifstream in(port_file);
    std::getline(in, port);
    if (!port.empty()) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    int wstatus;
    if (waitpid(pid, &wstatus, WNOHANG) == pid) {
      std::fprintf(stderr, "%s exited during start-up\n", what);
      return "";
    }
  }
  if (port.empty()) std::fprintf(stderr, "%s wrote no port file in 10 s\n", what);
  return port;
}

// The echo floor's process: serve until SIGTERM.
int ServeEcho(const std::string& port_file) {
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGTERM);
  sigaddset(&set, SIGINT);
  pthread_sigmask(SIG_BLOCK, &set, nullptr);
  bench::EchoService service;
  int port = 0;
  grpc::ServerBuilder builder;
  builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
  builder.SetMaxReceiveMessageSize(16 << 20);
  builder.RegisterService(&service);
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  if (!server || port == 0) return std::fprintf(stderr, "echo server failed\n"), 1;
  {
    std::ofstream out(port_file + ".tmp");
    out << port << "\n";
  }
  std::filesystem::rename(port_file + ".tmp", port_file);
  int sig = 0;
  sigwait(&set, &sig);
  server->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(1));
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"rubid Observe vs a bare gRPC echo: throughput, latency and memory per episode"};
  std::string rubid, out_file, work_dir;
  double seconds = 6.0, warmup = 0.2;
  int channels = 4, idle_episodes = 10000, rounds = 6;
  std::vector<int> concurrency = {1, 8, 64};
  app.add_option("--rubid", rubid, "rubid binary (default: ../server/rubid next to this binary)");
  app.add_option("--seconds", seconds, "Measured seconds per server and cell")
      ->check(CLI::Range(0.1, 600.0))
      ->capture_default_str();
  app.add_option("--warmup", warmup, "Warm-up seconds per slice")->capture_default_str();
  app.add_option("--rounds", rounds, "Alternating echo/rubid slices per cell")
      ->check(CLI::Range(1, 100))
      ->capture_default_str();
  app.add_option("--channels", channels, "Client channels (callers spread over them)")
      ->check(CLI::Range(1, 64))
      ->capture_default_str();
  app.add_option("--concurrency", concurrency, "Concurrent callers per cell")
      ->capture_default_str();
  app.add_option("--idle-episodes", idle_episodes, "Episodes opened for the memory measurement")
      ->check(CLI::Range(0, 1000000))
      ->capture_default_str();
  app.add_option("--work-dir", work_dir,
                 "Where the 136-label model is written (default: a temp dir)");
  app.add_option("--out", out_file, "Also write the markdown report here");
  std::string serve_echo;
  app.add_option("--serve-echo", serve_echo,
                 "Internal: run only the echo server, writing its port to this file");
  CLI11_PARSE(app, argc, argv);
  if (!serve_echo.empty()) return ServeEcho(serve_echo);
  if (rubid.empty()) {
    rubid = (std::filesystem::read_symlink("/proc/self/exe").parent_path().parent_path() /
             "server" / "rubid")
                .string();
  }
  if (!std::filesystem::exists(rubid)) {
    std::fprintf(stderr, "rubi-bench-aor: rubid not found at %s (use --rubid)\n", rubid.c_str());
    return 1;
  }
  if (work_dir.empty()) {
    work_dir =
        (std::filesystem::temp_directory_path() / absl::StrCat("rubi-bench-", getpid())).string();
  }
  std::filesystem::create_directories(work_dir);

  // A 136-label simulated model (GERMS's label count); no Dirichlet fit needed.
  rubi::aor::SimOptions sim;
  sim.num_objects = kLabels;
  sim.train_tracks_per_arm = 2;
  sim.test_tracks_per_arm = 1;
  sim.fit_dirichlet = false;
  sim.model_name = kModelName;
  auto world = rubi::aor::GenerateSimWorld(sim);
  if (!world.ok()) return std::fprintf(stderr, "%s\n", world.status().ToString().c_str()), 1;
  auto model = rubi::aor::BuildSimModel(*world, sim);
  if (!model.ok()) return std::fprintf(stderr, "%s\n", model.status().ToString().c_str()), 1;
  const std::string model_dir = work_dir + "/" + kModelName;
  if (auto s = rubi::aor::SaveObjectModel(*model, model_dir, rubi::aor::SimModelCard(*world, sim));
      !s.ok()) {
    return std::fprintf(stderr, "%s\n", s.ToString().c_str()), 1;
  }
  std::fprintf(stderr, "model %s written to %s\n", kModelName, model_dir.c_str());

  // Echo floor: this binary again, as a child process.
  const std::string echo_port_file = work_dir + "/echo.port";
  std::filesystem::remove(echo_port_file);
  const pid_t echo_pid = SpawnChild(std::filesystem::read_symlink("/proc/self/exe").string(),
                                    {"--serve-echo", echo_port_file});
  const std::string echo_port = WaitForPortFile(echo_port_file, echo_pid, "echo server");
  if (echo_port.empty()) return kill(echo_pid, SIGTERM), 1;

  // rubid, exec'd.
  const std::string port_file = work_dir + "/rubid.port";
  std::filesystem::remove(port_file);
  const pid_t pid = SpawnChild(
      rubid, {"--listen", "127.0.0.1:0", "--port-file", port_file, "--metrics-listen", "",
              "--model-dir", model_dir, "--max-episodes", std::to_string(idle_episodes + 10000),
              // The idle episodes come from a few connections: no per-client cap.
              "--episodes-per-client", "0", "--streams-per-client", "0", "--idle-timeout", "3600",
              "--log-level", "warn"});
  const std::string rubid_port = WaitForPortFile(port_file, pid, "rubid");
  if (rubid_port.empty()) {
    kill(pid, SIGTERM);
    kill(echo_pid, SIGTERM);
    return 1;
  }
  std::fprintf(stderr, "rubid pid %d on port %s; echo pid %d on port %s\n", pid, rubid_port.c_str(),
               echo_pid, echo_port.c_str());

  auto echo_ch = MakeChannels("127.0.0.1:" + echo_port, channels);
  auto rubid_ch = MakeChannels("127.0.0.1:" + rubid_port, channels);
  const auto beliefs = MakeBeliefs();

  struct Row {
    std::string shape;
    int callers;
    CellResult echo, rubid;
  };
  std::vector<Row> rows;
  for (int stream = 0; stream < 2; ++stream) {
    for (int n : concurrency) {
      Row row{stream ? "stream" : "unary", n, {}, {}};
      std::fprintf(stderr, "cell %s x %d ...\n", row.shape.c_str(), n);
      // Alternate short slices of echo and rubid so that other load on the
      // machine falls on both sides alike.
      Samples echo, rubid_samples;
      for (int r = 0; r < rounds; ++r) {
        RunSlice(
            n, warmup, seconds / rounds,
            [&](int i, const std::atomic<bool>& stop, const Record& rec) {
              auto stub = bench::BenchEcho::NewStub(echo_ch[i % echo_ch.size()]);
              return stream ? bench::EchoBidi(stub.get(), stop, rec, beliefs[0])
                            : bench::EchoUnary(stub.get(), stop, rec, beliefs[0]);
            },
            &echo);
        RunSlice(
            n, warmup, seconds / rounds,
            [&](int i, const std::atomic<bool>& stop, const Record& rec) {
              auto stub = v1::ActiveRecognition::NewStub(rubid_ch[i % rubid_ch.size()]);
              return stream ? RubidStream(stub.get(), i, stop, rec, beliefs)
                            : RubidUnary(stub.get(), i, stop, rec, beliefs);
            },
            &rubid_samples);
      }
      row.echo = echo.Summarise();
      row.rubid = rubid_samples.Summarise();
      rows.push_back(row);
    }
  }

  // Memory per idle episode.
  const long rss_before = ReadRssKb(pid);
  std::atomic<long> opened{0}, start_errors{0};
  {
    std::vector<std::thread> threads;
    const int nthreads = 8;
    for (int t = 0; t < nthreads; ++t) {
      threads.emplace_back([&, t] {
        auto stub = v1::ActiveRecognition::NewStub(rubid_ch[t % rubid_ch.size()]);
        for (int i = t; i < idle_episodes; i += nthreads) {
          v1::StartEpisodeRequest req = BenchStart(9000000 + i);
          req.set_max_steps(0);  // the daemon's default
          v1::StartEpisodeResponse resp;
          grpc::ClientContext ctx;
          SetDeadline(&ctx);
          if (stub->StartEpisode(&ctx, req, &resp).ok())
            ++opened;
          else
            ++start_errors;
        }
      });
    }
    for (auto& t : threads) t.join();
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  const long rss_after = ReadRssKb(pid);

  std::string report = absl::StrFormat(
      "# rubid Observe vs bare gRPC echo (%d labels)\n\n"
      "%.1f s per server and cell in %d alternating slices (%.1f s warm-up each), %d client "
      "channels, one thread per caller (sync "
      "API), %u hardware threads. Echo: callback service in its own process, %d floats in / %d "
      "out. "
      "rubid: exec'd child, policy random, max_steps 1000, belief input, naive Bayes.\n\n"
      "| shape | callers | echo calls/s | echo p50 ms | echo p99 ms | rubid calls/s | rubid p50 "
      "ms | rubid p99 ms | throughput ratio | p99 ratio | errors (echo/rubid) |\n"
      "|---|---|---|---|---|---|---|---|---|---|---|\n",
      kLabels, seconds, rounds, warmup, channels, std::thread::hardware_concurrency(), kLabels,
      kEchoReplyFloats);
  for (const Row& r : rows) {
    const double tr = r.echo.calls_per_s > 0 ? r.rubid.calls_per_s / r.echo.calls_per_s : 0;
    const double pr = r.echo.p99_ms > 0 ? r.rubid.p99_ms / r.echo.p99_ms : 0;
    absl::StrAppend(
        &report, absl::StrFormat("| %s | %d | %s | %.3f | %.3f | %s | %.3f | %.3f | %.2f | %.2f "
                                 "| %d/%d |\n",
                                 r.shape == "stream" ? "stream (echo: bidi ping-pong)" : "unary",
                                 r.callers, Fmt(r.echo.calls_per_s), r.echo.p50_ms, r.echo.p99_ms,
                                 Fmt(r.rubid.calls_per_s), r.rubid.p50_ms, r.rubid.p99_ms, tr, pr,
                                 r.echo.errors, r.rubid.errors));
  }
  const double delta_mb = (rss_after - rss_before) / 1024.0;
  absl::StrAppend(
      &report,
      absl::StrFormat("\nThroughput ratio = rubid calls/s / echo calls/s; p99 ratio = rubid p99 / "
                      "echo p99.\n\n## Memory per idle episode\n\n"
                      "%d of %d episodes opened (%d errors). rubid VmRSS %.1f MB before, %.1f MB "
                      "after: **%.1f MB for %d episodes, %.1f KB/episode** (goal: < 200 MB for "
                      "10k).\n",
                      opened.load(), idle_episodes, start_errors.load(), rss_before / 1024.0,
                      rss_after / 1024.0, delta_mb, opened.load(),
                      opened > 0 ? (rss_after - rss_before) / static_cast<double>(opened) : 0.0));

  kill(pid, SIGTERM);
  int wstatus = 0;
  waitpid(pid, &wstatus, 0);
  kill(echo_pid, SIGTERM);
  waitpid(echo_pid, nullptr, 0);
  std::printf("%s", report.c_str());
  if (!out_file.empty()) {
    std::ofstream out(out_file);
    out << report;
    if (!out) return std::fprintf(stderr, "cannot write %s\n", out_file.c_str()), 1;
  }
  const bool ok = WIFEXITED(wstatus) && WEXITSTATUS(wstatus) == 0;
  if (!ok) std::fprintf(stderr, "warning: rubid did not exit cleanly on SIGTERM\n");
  return 0;
}
