// rubi-bench-faces: the face pipeline's speed, side by side in one run (issue 3 item 9):
//   (a) face-api 1.7.15 in Node (tfjs wasm, one thread) - its own detectAllFaces chain with the
//       Tiny detector at our input size + landmarks + expressions + descriptors (tests/node/
//       bench.mjs), on the very same pixels (raw RGB files written here);
//   (b) FacePipeline::Analyze in this process (cv::setNumThreads(1), one net set);
//   (c) a real rubid, exec'd (--faces true, one face worker, Tiny detector, SQLite store on a
//       temp file and/or :memory:), driven with raw BGR frames through AnalyzeFrame (one call at
//       a time) and StreamFrames (WAIT policy, so every frame is analysed).
// Frames: 640x480 grey canvas with 1, 2 or 3 Yale scenes pasted on it (the same frames as
// rubi-faces-bench); the three subjects are enrolled on both (b) and (c), so identity includes
// the classifier's decision. Every side runs on the same CPU (sched_setaffinity on this thread,
// on rubid and on node), so frames/s is per core; the bench's gRPC client threads run on the
// other CPUs. The sides alternate in slices so that background load (other builds on the
// machine) hits all of them alike. Prints a markdown table; --out writes it into the
// "bench-faces" section of docs/faces-results.md.
#include <sched.h>
#include <signal.h>

#include <CLI/CLI.hpp>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "loadtest/bench_faces_sides.h"
#include "models/aor/object_model.h"
#include "models/aor/sim.h"
#include "models/faces/pipeline.h"
#include "models/faces/tools/bench_frames.h"
#include "models/faces/tools/results_file.h"
#include "models/faces/tracker.h"

using namespace rubi;               // NOLINT: a tool's main file
using namespace rubi::bench_faces;  // NOLINT

int main(int argc, char** argv) {
  CLI::App app("Face pipeline speed: face-api in Node vs in-process vs rubid over gRPC");
  std::string repo = ".", shared = "../shared", faceapi = "var/models/face-api", rubid, out;
  std::string work_dir, node_dir, stores = "file,memory";
  int iterations = 10, stream_frames = 30, slices = 3, cpu = -1;
  bool skip_node = false;
  app.add_option("--repo", repo, "repository root (tests/node)");
  app.add_option("--shared", shared, "shared folder (data/faces/yale/png)");
  app.add_option("--faceapi", faceapi, "face-api weights directory");
  app.add_option("--rubid", rubid, "rubid binary (default: ../server/rubid next to this binary)");
  app.add_option("--out", out, "Markdown file to write the 'bench-faces' section into");
  app.add_option("--work-dir", work_dir, "temp dir for frames, stores and logs (default: mkdtemp)");
  app.add_option("--node-dir", node_dir, "where tests/node is installed (default: <work>/node)");
  app.add_option("--stores", stores, "rubid stores to run: file, memory or file,memory");
  app.add_option("--iterations", iterations, "timed frames per side, face count and slice")
      ->check(CLI::Range(1, 10000));
  app.add_option("--stream-frames", stream_frames, "frames per stream and slice")
      ->check(CLI::Range(2, 100000));
  app.add_option("--slices", slices, "alternating slices")->check(CLI::Range(1, 100));
  app.add_option("--cpu", cpu, "CPU every side runs on (default: the last allowed one)");
  app.add_flag("--skip-node", skip_node, "do not run face-api in Node");
  CLI11_PARSE(app, argc, argv);
  std::string command = "rubi-bench-faces";
  for (int i = 1; i < argc; ++i) command += std::string(" ") + argv[i];
  cv::setNumThreads(1);

  cpu_set_t allowed;
  sched_getaffinity(0, sizeof(allowed), &allowed);
  if (cpu < 0) {
    for (int i = 0; i < CPU_SETSIZE; ++i) {
      if (CPU_ISSET(i, &allowed)) cpu = i;
    }
  }
  if (rubid.empty()) {
    rubid = (fs::read_symlink("/proc/self/exe").parent_path() / "../server/rubid").string();
  }
  if (work_dir.empty()) {
    char tmpl[] = "/tmp/rubi-bench-faces-XXXXXX";
    if (!mkdtemp(tmpl)) return std::perror("mkdtemp"), 1;
    work_dir = tmpl;
  }
  const fs::path work = fs::absolute(work_dir), yale = fs::absolute(shared) / "data/faces/yale/png";
  fs::create_directories(work);
  faceapi = fs::absolute(faceapi).string();
  repo = fs::absolute(repo).string();
  if (!node_dir.empty()) node_dir = fs::absolute(node_dir).string();

  // rubid needs no object model for faces; a tiny simulated one keeps it as a classroom runs it
  // (active recognition on).
  aor::SimOptions sim;
  sim.num_objects = 4;
  sim.train_tracks_per_arm = 2;
  sim.test_tracks_per_arm = 1;
  sim.fit_dirichlet = false;
  sim.model_name = "bench-faces-sim";
  const std::string model_dir = (work / sim.model_name).string();
  absl::Status saved;
  if (auto world = aor::GenerateSimWorld(sim); !world.ok()) {
    saved = world.status();
  } else if (auto model = aor::BuildSimModel(*world, sim); !model.ok()) {
    saved = model.status();
  } else {
    saved = aor::SaveObjectModel(*model, model_dir, aor::SimModelCard(*world, sim));
  }
  if (!saved.ok()) return std::fprintf(stderr, "sim model: %s\n", saved.ToString().c_str()), 1;

  // Frames, and the raw RGB copies Node reads.
  std::vector<cv::Mat> frames;
  for (int n = 1; n <= kMaxFaces; ++n) {
    cv::Mat f = rubi::faces::tools::BenchFrame(yale, n);
    if (f.empty()) return std::fprintf(stderr, "Yale PNGs not found under %s\n", yale.c_str()), 1;
    cv::Mat rgb;
    cv::cvtColor(f, rgb, cv::COLOR_BGR2RGB);
    std::ofstream(work / absl::StrFormat("frame%d.rgb", n), std::ios::binary)
        .write(reinterpret_cast<const char*>(rgb.data),
               static_cast<std::streamsize>(rgb.total() * 3));
    cv::imwrite((work / absl::StrFormat("frame%d.png", n)).string(), f);
    frames.push_back(f);
  }

  // (b) the in-process pipeline, configured as rubid configures it.
  faces::PipelineConfig pc;
  pc.detector.faceapi_dir = faceapi;
  pc.detector.kind = faces::DetectorKind::kTinyFaceDetector;
  pc.identity = faces::IdentityPipeline::kDeep;
  pc.workers = 1;
  const int input_size = pc.detector.tiny_input_size;
  auto pipeline = faces::FacePipeline::Create(pc);
  if (!pipeline.ok()) return std::fprintf(stderr, "%s\n", pipeline.status().ToString().c_str()), 1;
  // (b') tracks on: 3 cameras, each a 5 frames/s sequence of the 3-face frame drifting right by
  // one pixel per frame (a smooth walk; camera c starts c pixels in), every camera with its own
  // FaceTracker around Analyze (skip_identity for confident tracks, as rubid's streams run).
  constexpr int kCameras = 3;
  const int seq_len = 2 * iterations + 8;
  std::vector<std::vector<cv::Mat>> seq(kCameras);
  for (int c = 0; c < kCameras; ++c) {
    for (int k = 0; k < seq_len; ++k) {
      const int dx = c + k;
      cv::Mat f(frames[kMaxFaces - 1].size(), CV_8UC3, cv::Scalar(120, 120, 120));
      frames[kMaxFaces - 1](cv::Rect(0, 0, f.cols - dx, f.rows))
          .copyTo(f(cv::Rect(dx, 0, f.cols - dx, f.rows)));
      seq[c].push_back(f);
    }
  }
  std::vector<faces::LabelledFeature> enrolled;
  for (const char* who : kWho) {
    auto f = (*pipeline)->EnrollmentFeature(
        cv::imread((yale / (std::string(who) + ".noglasses.png")).string()), false);
    if (!f.ok())
      return std::fprintf(stderr, "enrol %s: %s\n", who, f.status().ToString().c_str()), 1;
    enrolled.push_back({who, *f});
  }
  auto classifier = faces::TrainIdentityClassifier(faces::IdentityPipeline::kDeep, enrolled);
  if (!classifier.ok())
    return std::fprintf(stderr, "%s\n", classifier.status().ToString().c_str()), 1;

  // (a) Node.
  NodeSide node;
  if (skip_node)
    node.skip = "--skip-node";
  else
    node = InstallNode(repo, node_dir.empty() ? work / "node" : fs::path(node_dir));
  if (!node.skip.empty()) std::printf("Node side skipped: %s\n", node.skip.c_str());

  // (c) rubid(s).
  std::vector<Rubid> rubids;
  for (absl::string_view s : absl::StrSplit(stores, ',')) {
    Rubid r;
    r.name = std::string(s);
    if (r.name != "file" && r.name != "memory") {
      return std::fprintf(stderr, "--stores: '%s' is neither file nor memory\n", r.name.c_str()), 2;
    }
    const std::string store = r.name == "file" ? (work / "rubi.db").string() : ":memory:";
    absl::Status st = StartRubid(rubid, store, work, model_dir, faceapi, cpu, &r);
    if (st.ok()) st = EnrollOnRubid(*r.client, yale);
    if (!st.ok()) {
      std::fprintf(stderr, "rubid (%s store): %s\n", r.name.c_str(), st.ToString().c_str());
      for (Rubid& x : rubids) kill(x.pid, SIGTERM);
      if (r.pid > 0) kill(r.pid, SIGTERM);
      return 1;
    }
    rubids.push_back(std::move(r));
  }
  std::fprintf(stderr, "work dir %s, every side on CPU %d\n", work.c_str(), cpu);

  std::vector<Samples> node_s(kMaxFaces), inproc(kMaxFaces);
  Samples tracked;             // per frame of the 3-camera sequence, tracks on
  size_t tracked_skipped = 0;  // faces whose descriptor the trackers skipped
  std::map<std::string, std::vector<Samples>> unary, stream;
  std::string backend = "-";
  for (int slice = 0; slice < slices; ++slice) {
    std::fprintf(stderr, "slice %d/%d\n", slice + 1, slices);
    if (node.skip.empty() &&
        !RunNode(node, work, faceapi, input_size, iterations, cpu, &node_s, &backend)) {
      node.skip = "bench.mjs failed (see " + (work / "node.log").string() + ")";
    }
    for (int n = 1; n <= kMaxFaces; ++n) {
      const cv::Mat& frame = frames[n - 1];
      // In-process on the same CPU as the others, then back to all CPUs for the client.
      PinTo(0, cpu);
      Samples& s = inproc[n - 1];
      for (int i = 0; i < iterations + 1; ++i) {
        const auto t0 = Clock::now();
        auto r = (*pipeline)->Analyze(frame, classifier->get());
        const double ms = MsSince(t0);
        if (!r.ok()) return std::fprintf(stderr, "%s\n", r.status().ToString().c_str()), 1;
        if (i == 0) continue;
        s.total.push_back(ms);
        s.detect.push_back(r->times.detect_ms), s.landmarks.push_back(r->times.landmarks_ms);
        s.identity.push_back(r->times.identity_ms), s.expression.push_back(r->times.expression_ms);
        s.faces = r->faces.size();
      }
      if (n == kMaxFaces) {  // the 3-camera sequence, cameras interleaved frame by frame
        std::vector<faces::FaceTracker> trackers(kCameras);
        const absl::Time start = absl::Now();
        for (int k = 0; k < seq_len; ++k) {
          for (int c = 0; c < kCameras; ++c) {
            std::vector<faces::FaceTracker::Assignment> assigned;
            faces::AnalyzeOptions opts;
            const absl::Time at = start + absl::Milliseconds(200 * k);
            opts.skip_identity = [&](const std::vector<faces::AnalyzedFace>& fs) {
              assigned = trackers[c].Associate(at, fs);
              std::vector<bool> skip;
              for (const auto& a : assigned) skip.push_back(a.skip_identity);
              return skip;
            };
            const auto t0 = Clock::now();
            auto r = (*pipeline)->Analyze(seq[c][k], classifier->get(), opts);
            if (!r.ok()) return std::fprintf(stderr, "%s\n", r.status().ToString().c_str()), 1;
            trackers[c].Observe(assigned, r->faces);
            const double ms = MsSince(t0);
            if (k < 2) continue;  // warm-up: the first frames of every track
            for (const auto& a : assigned) tracked_skipped += a.skip_identity;
            tracked.total.push_back(ms);
            tracked.detect.push_back(r->times.detect_ms);
            tracked.landmarks.push_back(r->times.landmarks_ms);
            tracked.identity.push_back(r->times.identity_ms);
            tracked.expression.push_back(r->times.expression_ms);
            tracked.faces = r->faces.size();
          }
        }
      }
      sched_setaffinity(0, sizeof(allowed), &allowed);
      const v1::Frame proto = ToFrame(frame);
      for (Rubid& r : rubids) {
        auto& u = unary[r.name];
        auto& st = stream[r.name];
        u.resize(kMaxFaces), st.resize(kMaxFaces);
        absl::Status a = RunUnary(*r.client, proto, iterations, &u[n - 1]);
        if (a.ok()) a = RunStream(*r.client, proto, stream_frames, &st[n - 1]);
        if (!a.ok()) {
          std::fprintf(stderr, "rubid (%s store): %s\n", r.name.c_str(), a.ToString().c_str());
          for (Rubid& x : rubids) kill(x.pid, SIGTERM);
          return 1;
        }
      }
    }
  }
  for (Rubid& r : rubids) {
    kill(r.pid, SIGTERM);
    WaitExit(r.pid);
  }

  // ---- report ----
  std::ifstream la("/proc/loadavg");
  std::string load;
  la >> load;
  std::ostringstream md;
  md << "## Speed side by side (rubi-bench-faces)\n\nCommand (from the repository root):\n\n```\n"
     << command << "\n```\n\n"
     << "640x480 frames with 1-3 Yale scenes on a grey canvas (the same pixels for every side: "
        "Node reads the raw RGB the bench wrote). Tiny face detector at input "
     << input_size
     << ", 68-point landmarks, 128-d descriptor with a 3-person classifier, expressions. Every "
        "side on one CPU (CPU "
     << cpu << "), one thread: Node " << backend
     << " (face-api 1.7.15, single-threaded wasm in Node); in-process FacePipeline::Analyze "
        "(cv::setNumThreads(1)); rubid with --face-workers 1, OPENCV_FOR_THREADS_NUM=1, pinned "
        "to that CPU (its gRPC threads too), raw BGR frames, the client on the other CPU(s). "
     << slices << " alternating slices of " << iterations << " frames per side and face count ("
     << stream_frames << " per stream), after warm-up. Load average at the end: " << load
     << ".\n\n";
  md << "Per-stage latency, ms (medians; Node's stages are differences of its chained tasks' "
        "medians, see tests/node/bench.mjs; rubid's are its own StageTimings):\n\n"
     << "| side | faces | found | detect | landmarks | identity | expression | end to end p50 | "
        "p99 | frames/s |\n|---|---|---|---|---|---|---|---|---|---|\n";
  auto row = [&](const std::string& side, int n, const Samples& s, double fps) {
    const std::string line =
        absl::StrFormat("| %s | %d | %zu | %.1f | %.1f | %.1f | %.1f | %.1f | %.1f | %.1f |\n",
                        side, n, s.faces, Median(s.detect), Median(s.landmarks), Median(s.identity),
                        Median(s.expression), Median(s.total), Quantile(s.total, 0.99), fps);
    md << line;
    std::printf("%s", line.c_str());
  };
  for (int n = 1; n <= kMaxFaces; ++n) {
    const int i = n - 1;
    if (node.skip.empty()) row("Node face-api", n, node_s[i], 1000.0 / Mean(node_s[i].total));
    row("in-process", n, inproc[i], 1000.0 / Mean(inproc[i].total));
    for (Rubid& r : rubids) {
      row("rubid AnalyzeFrame (" + r.name + " store)", n, unary[r.name][i],
          1000.0 / Mean(unary[r.name][i].total));
      const Samples& st = stream[r.name][i];
      row("rubid StreamFrames (" + r.name + " store)", n, st, 1000.0 * st.frames / st.wall_ms);
    }
  }
  if (!tracked.total.empty()) {
    row("in-process, tracks on (3 cameras)", kMaxFaces, tracked, 1000.0 / Mean(tracked.total));
  }
  md << "\nframes/s: one call at a time = 1000 / mean latency; StreamFrames = frames / wall "
        "time of the stream (the next frame is already waiting, so this is throughput). Stream "
        "latency runs from the start of a frame's Write to its analysis, so it includes the "
        "frame waiting behind the one being analysed.\n\n"
     << "Ratios (medians of end-to-end latency; frames/s is per core since every side has one "
        "CPU):\n\n| faces | ours vs Node (speed-up) |";
  for (Rubid& r : rubids) md << " AnalyzeFrame overhead vs in-process (" << r.name << ") |";
  for (Rubid& r : rubids) md << " StreamFrames frames/s (" << r.name << ") vs in-process |";
  md << "\n|---|---|";
  for (size_t k = 0; k < 2 * rubids.size(); ++k) md << "---|";
  md << "\n";
  for (int n = 1; n <= kMaxFaces; ++n) {
    const int i = n - 1;
    const double in = Median(inproc[i].total);
    md << "| " << n << " | "
       << (node.skip.empty() ? absl::StrFormat("%.1fx", Median(node_s[i].total) / in)
                             : "skipped: " + node.skip)
       << " |";
    for (Rubid& r : rubids) {
      md << absl::StrFormat(" %+.1f%% |", 100.0 * (Median(unary[r.name][i].total) / in - 1));
    }
    for (Rubid& r : rubids) {
      const Samples& st = stream[r.name][i];
      const double fps = 1000.0 * st.frames / st.wall_ms, in_fps = 1000.0 / Mean(inproc[i].total);
      md << absl::StrFormat(" %.1f vs %.1f (%+.1f%%) |", fps, in_fps, 100.0 * (in_fps / fps - 1));
    }
    md << "\n";
  }
  if (!tracked.total.empty()) {
    md << "\nTracks on (issue 14 item 5): 3 cameras x " << seq_len - 2
       << " timed frames per slice of the 3-face frame drifting 1 px per frame (5 frames/s capture "
          "times), one FaceTracker per camera, descriptor skipped for confident tracks ("
       << tracked_skipped << " of " << tracked.total.size() * kMaxFaces
       << " faces skipped); Node has no tracks, so its 3-face frame is its cost for every frame "
          "of the sequence. Speed-up, means (the sequence mixes skipping and refresh frames): "
       << (node.skip.empty()
               ? absl::StrFormat("%.1fx", Mean(node_s[kMaxFaces - 1].total) / Mean(tracked.total))
               : "skipped: " + node.skip)
       << "; medians: "
       << (node.skip.empty() ? absl::StrFormat("%.1fx", Median(node_s[kMaxFaces - 1].total) /
                                                            Median(tracked.total))
                             : "skipped")
       << " (goal >= 10x).\n";
  }
  md << "\nGoals (issue 3 item 9): >= 5x faster than face-api in Node; gRPC overhead <= 10%; "
        ">= 20 frames/s per core end to end with one face.\n";
  std::printf("\n%s", md.str().c_str());
  if (!out.empty() && !faces::tools::WriteResultsSection(out, "bench-faces", md.str())) {
    return std::fprintf(stderr, "cannot write %s\n", out.c_str()), 1;
  }
  return 0;
}
