// The sides of rubi-bench-faces; see bench_faces_sides.h.
#include "loadtest/bench_faces_sides.h"

#include <sched.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <nlohmann/json.hpp>
#include <numeric>
#include <opencv2/imgcodecs.hpp>
#include <sstream>
#include <thread>

#include "absl/strings/str_format.h"

namespace rubi::bench_faces {

namespace {
void Append(std::vector<double>* to, const std::vector<double>& from) {
  to->insert(to->end(), from.begin(), from.end());
}
}  // namespace

double MsSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

double Quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(q * static_cast<double>(v.size())))];
}
double Median(const std::vector<double>& v) { return Quantile(v, 0.5); }
double Mean(const std::vector<double>& v) {
  return v.empty() ? 0 : std::accumulate(v.begin(), v.end(), 0.0) / static_cast<double>(v.size());
}

void PinTo(pid_t pid, int cpu) {
  cpu_set_t set;
  CPU_ZERO(&set);
  CPU_SET(cpu, &set);
  sched_setaffinity(pid, sizeof(set), &set);
}

pid_t Spawn(const std::vector<std::string>& argv_in, int cpu, const std::string& log) {
  std::fflush(stdout);  // or the child repeats what is still buffered
  std::fflush(stderr);
  const pid_t pid = fork();
  if (pid == 0) {
    prctl(PR_SET_PDEATHSIG, SIGTERM);  // never outlive the bench
    if (cpu >= 0) PinTo(0, cpu);
    setenv("OPENCV_FOR_THREADS_NUM", "1", 1);
    if (!log.empty()) {
      if (FILE* f = std::freopen(log.c_str(), "w", stdout)) dup2(fileno(f), 2);
    }
    std::vector<char*> argv;
    for (const std::string& a : argv_in) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    execvp(argv[0], argv.data());
    std::perror("execvp");
    _exit(127);
  }
  return pid;
}

int WaitExit(pid_t pid) {
  int status = 0;
  if (waitpid(pid, &status, 0) != pid) return -1;
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

// ---- (a) Node ----------------------------------------------------------------------------------

NodeSide InstallNode(const fs::path& repo, const fs::path& dir) {
  NodeSide n;
  n.dir = dir;
  if (std::system("node --version > /dev/null 2>&1") != 0) {
    n.skip = "node is not on PATH (install nodejs)";
    return n;
  }
  fs::create_directories(dir);
  const std::string src = (repo / "tests/node").string();
  const std::string cmd = "cd '" + dir.string() + "' && flock .install.lock sh -c 'cp " + src +
                          "/package.json " + src + "/package-lock.json " + src +
                          "/bench.mjs . && (test -d node_modules/@vladmandic/face-api || npm ci "
                          "--prefer-offline --no-audit --no-fund --loglevel=error > npm-ci.log "
                          "2>&1)'";
  if (std::system(cmd.c_str()) != 0) {
    n.skip = "npm ci failed in " + dir.string() +
             " (see npm-ci.log; needs the npm registry or a "
             "warm npm cache once)";
  }
  return n;
}

// One Node process over all frames; appends its samples. False (with a message) on failure.
bool RunNode(const NodeSide& node, const fs::path& work, const std::string& faceapi, int input_size,
             int iterations, int cpu, std::vector<Samples>* out, std::string* backend) {
  nlohmann::json job;
  job["model_dir"] = fs::absolute(faceapi).string();
  job["input_size"] = input_size;
  job["score_threshold"] = 0.5;
  job["iterations"] = iterations;
  job["warmup"] = 2;
  for (int n = 1; n <= kMaxFaces; ++n) {
    job["frames"].push_back({{"id", std::to_string(n)},
                             {"raw", (work / absl::StrFormat("frame%d.rgb", n)).string()},
                             {"width", 640},
                             {"height", 480}});
  }
  const fs::path job_path = work / "node-job.json", out_path = work / "node-out.json";
  std::ofstream(job_path) << job.dump();
  fs::remove(out_path);
  const pid_t pid =
      Spawn({"node", (node.dir / "bench.mjs").string(), job_path.string(), out_path.string()}, cpu,
            (work / "node.log").string());
  if (WaitExit(pid) != 0) {
    std::fprintf(stderr, "node bench.mjs failed; see %s\n", (work / "node.log").c_str());
    return false;
  }
  try {
    std::ifstream in(out_path);
    const nlohmann::json r = nlohmann::json::parse(in);
    *backend = r.value("backend", "?") + " (tfjs " + r.value("tfjs", "?") + ")";
    for (const auto& f : r.at("frames")) {
      Samples& s = (*out)[std::stoi(f.at("id").get<std::string>()) - 1];
      s.faces = f.at("faces").get<size_t>();
      const auto& sm = f.at("samples");
      const auto d = sm.at("D").get<std::vector<double>>();
      const auto dl = sm.at("DL").get<std::vector<double>>();
      const auto dle = sm.at("DLE").get<std::vector<double>>();
      const auto dler = sm.at("DLER").get<std::vector<double>>();
      Append(&s.detect, d);
      Append(&s.total, dler);
      // Stage = difference of the chains' medians within this slice (same iterations).
      s.landmarks.push_back(Median(dl) - Median(d));
      s.expression.push_back(Median(dle) - Median(dl));
      s.identity.push_back(Median(dler) - Median(dle));
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "cannot read %s: %s\n", out_path.c_str(), e.what());
    return false;
  }
  return true;
}

// ---- (c) rubid ---------------------------------------------------------------------------------

absl::Status StartRubid(const std::string& binary, const std::string& store, const fs::path& work,
                        const std::string& model_dir, const std::string& faceapi, int cpu,
                        Rubid* r) {
  const std::string port_file = (work / ("rubid-" + r->name + ".port")).string();
  fs::remove(port_file);
  // rubid's Tiny input size is the PipelineConfig default, the same as the in-process side's.
  const std::vector<std::string> args = {binary,
                                         "--listen",
                                         "127.0.0.1:0",
                                         "--port-file",
                                         port_file,
                                         "--metrics-listen",
                                         "",
                                         "--model-dir",
                                         model_dir,
                                         "--faces",
                                         "true",
                                         "--faceapi-dir",
                                         faceapi,
                                         "--face-detector",
                                         "tiny",
                                         "--face-identity",
                                         "deep",
                                         "--face-workers",
                                         "1",
                                         "--store",
                                         store,
                                         "--stream-drop-policy",
                                         "wait",
                                         "--log-level",
                                         "warn"};
  r->pid = Spawn(args, cpu, (work / ("rubid-" + r->name + ".log")).string());
  std::string port;
  for (int i = 0; i < 600 && port.empty(); ++i) {  // model loading takes a few seconds
    std::ifstream in(port_file);
    std::getline(in, port);
    if (!port.empty()) break;
    int st;
    if (waitpid(r->pid, &st, WNOHANG) == r->pid) {
      return absl::InternalError("rubid exited during start-up; see " +
                                 (work / ("rubid-" + r->name + ".log")).string());
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  if (port.empty()) return absl::DeadlineExceededError("rubid wrote no port file in 30 s");
  client::ClientOptions o;
  o.target = "127.0.0.1:" + port;
  o.timeout = std::chrono::seconds(30);
  r->client = std::make_unique<client::RubiClient>(o);
  if (!r->client->WaitForConnected(std::chrono::seconds(10))) {
    return absl::UnavailableError("cannot connect to rubid at " + o.target);
  }
  return absl::OkStatus();
}

absl::Status EnrollOnRubid(client::RubiClient& c, const fs::path& yale) {
  for (const char* who : kWho) {
    v1::EnrollPersonRequest req;
    req.set_classroom_id("bench");
    req.set_name(who);
    req.set_role(v1::ROLE_ADULT);
    std::ifstream in(yale / (std::string(who) + ".noglasses.png"), std::ios::binary);
    std::stringstream ss;
    ss << in.rdbuf();
    req.add_images()->mutable_image()->set_encoded(ss.str());
    auto p = c.EnrollPerson(req);
    if (!p.ok()) return p.status();
  }
  return absl::OkStatus();
}

v1::Frame ToFrame(const cv::Mat& bgr) {
  v1::Frame f;
  v1::RawImage* raw = f.mutable_image()->mutable_raw();
  raw->set_width(static_cast<uint32_t>(bgr.cols));
  raw->set_height(static_cast<uint32_t>(bgr.rows));
  raw->set_format(v1::PIXEL_FORMAT_BGR8);
  raw->set_pixels(std::string(reinterpret_cast<const char*>(bgr.data), bgr.total() * 3));
  f.set_camera_id("cam0");
  f.set_robot_id("bench-robot");
  f.set_classroom_id("bench");
  return f;
}

void AddServerTimes(const v1::FrameAnalysis& a, Samples* s) {
  s->decode.push_back(a.timings().decode_ms());
  s->detect.push_back(a.timings().detect_ms());
  s->landmarks.push_back(a.timings().landmarks_ms());
  s->identity.push_back(a.timings().identity_ms());
  s->expression.push_back(a.timings().expression_ms());
  s->faces = static_cast<size_t>(a.faces_size());
}

absl::Status RunUnary(client::RubiClient& c, v1::Frame frame, int iterations, Samples* s) {
  for (int i = 0; i < iterations + 1; ++i) {
    frame.set_sequence(static_cast<uint64_t>(i));
    const auto t0 = Clock::now();
    auto a = c.AnalyzeFrame(frame);
    const double ms = MsSince(t0);
    if (!a.ok()) return a.status();
    if (i == 0) continue;  // warm-up
    s->total.push_back(ms);
    AddServerTimes(*a, s);
  }
  return absl::OkStatus();
}

// One stream of `frames` frames (WAIT): a writer thread sends as fast as rubid lets it, this
// thread reads. Latency = from the start of the frame's Write to its analysis.
absl::Status RunStream(client::RubiClient& c, v1::Frame frame, int frames, Samples* s) {
  v1::Perception::Stub stub(c.channel());
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::minutes(5));
  auto stream = stub.StreamFrames(&ctx);
  std::vector<std::atomic<int64_t>> sent(static_cast<size_t>(frames));
  const auto t0 = Clock::now();
  std::thread writer([&] {
    for (int i = 0; i < frames; ++i) {
      frame.set_sequence(static_cast<uint64_t>(i));
      frame.set_drop_policy(i == 0 ? v1::DROP_POLICY_WAIT : v1::DROP_POLICY_UNSPECIFIED);
      sent[static_cast<size_t>(i)] = (Clock::now() - t0).count();
      if (!stream->Write(frame)) break;
    }
    stream->WritesDone();
  });
  v1::FrameAnalysis a;
  int got = 0;
  std::string error;
  while (stream->Read(&a)) {
    const int64_t now = (Clock::now() - t0).count();
    if (a.has_error() && error.empty()) error = a.error().message();
    if (a.sequence() < static_cast<uint64_t>(frames)) {
      const int64_t at = sent[a.sequence()];
      s->total.push_back(static_cast<double>(now - at) / 1e6);
    }
    AddServerTimes(a, s);
    ++got;
  }
  const double wall = MsSince(t0);
  writer.join();
  const grpc::Status st = stream->Finish();
  if (!st.ok()) return client::ToAbslStatus(st);
  if (!error.empty()) return absl::InternalError("stream analysis error: " + error);
  if (got != frames) {
    return absl::InternalError(absl::StrFormat("stream answered %d of %d frames", got, frames));
  }
  s->wall_ms += wall;
  s->frames += got;
  return absl::OkStatus();
}
}  // namespace rubi::bench_faces
