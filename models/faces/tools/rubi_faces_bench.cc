// rubi-faces-bench: per-stage latency of the in-process face pipeline on 640x480 frames with 1, 2
// and 3 faces (Yale scenes pasted on a grey canvas), single-threaded by default, and frames/s.
// Writes the "bench" section of docs/faces-results.md with the exact command.
//   rubi-faces-bench --shared ../shared --faceapi var/models/face-api --out docs/faces-results.md
// The same frames through rubid (AnalyzeFrame, StreamFrames) and face-api in Node:
// loadtest/rubi-bench-faces.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <numeric>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "models/faces/pipeline.h"
#include "models/faces/tools/bench_frames.h"
#include "models/faces/tools/results_file.h"

namespace {

namespace fs = std::filesystem;
using namespace rubi::faces;  // NOLINT: a tool's main file

std::string LoadAverage() {
  std::ifstream in("/proc/loadavg");
  std::string one;
  in >> one;
  return one.empty() ? "unknown" : one;
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[v.size() / 2];
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app("Per-stage latency and frames/s of the in-process face pipeline");
  std::string shared = "../shared", faceapi = "var/models/face-api", out, detector = "tiny";
  std::string identity = "deep", backends_arg = "xnnpack,opencv";
  int iterations = 30, threads = 1, tiny_size = 0;
  app.add_option("--shared", shared, "shared folder (data/faces/yale/png)");
  app.add_option("--faceapi", faceapi, "face-api weights directory");
  app.add_option("--out", out, "Markdown file to write the 'bench' section into (optional)");
  app.add_option("--detector", detector, "haar | tiny | ssd | yunet");
  app.add_option("--identity", identity, "deep | classic");
  app.add_option("--tiny-size", tiny_size, "tiny detector input (default: the config default)");
  app.add_option("--iterations", iterations, "timed frames per face count")
      ->check(CLI::Range(1, 100000));
  app.add_option("--threads", threads, "cv::setNumThreads")->check(CLI::Range(1, 64));
  app.add_option("--backends", backends_arg,
                 "comma-separated network backends to compare, frame by frame (xnnpack, opencv)");
  CLI11_PARSE(app, argc, argv);
  cv::setNumThreads(threads);
  std::string command = "rubi-faces-bench";
  for (int i = 1; i < argc; ++i) command += std::string(" ") + argv[i];

  auto kind = ParseDetectorName(detector);
  auto id = ParseIdentityPipeline(identity);
  if (!kind.ok() || !id.ok()) {
    std::fprintf(stderr, "%s\n", (!kind.ok() ? kind.status() : id.status()).ToString().c_str());
    return 2;
  }
  std::vector<NetBackend> backends;
  for (absl::string_view name : absl::StrSplit(backends_arg, ',')) {
    auto b = ParseNetBackend(std::string_view(name.data(), name.size()));
    if (!b.ok()) {
      std::fprintf(stderr, "%s\n", b.status().ToString().c_str());
      return 2;
    }
    backends.push_back(*b);
  }
  const fs::path yale = fs::path(shared) / "data/faces/yale/png";
  PipelineConfig c;
  c.detector.faceapi_dir = faceapi;
  c.detector.kind = *kind;
  c.detector.yunet_model = fs::path(shared) / "models/yunet/face_detection_yunet_2022mar.onnx";
  if (tiny_size) c.detector.tiny_input_size = tiny_size;
  c.identity = *id;
  c.workers = 1;
  // One pipeline per backend, each with a classifier over three enrolled people (its own
  // features) so that the identity stage includes the decision.
  std::vector<std::unique_ptr<FacePipeline>> pipelines;
  std::vector<std::shared_ptr<const IdentityClassifier>> classifiers;
  for (NetBackend b : backends) {
    c.detector.net_backend = b;
    auto p = FacePipeline::Create(c);
    if (!p.ok()) {
      std::fprintf(stderr, "%s\n", p.status().ToString().c_str());
      return 1;
    }
    std::vector<LabelledFeature> enrolled;
    for (const char* who : {"subject02", "subject05", "subject09"}) {
      cv::Mat g = cv::imread((yale / (std::string(who) + ".noglasses.png")).string());
      auto f = g.empty() ? absl::StatusOr<std::vector<float>>(absl::NotFoundError(who))
                         : (*p)->EnrollmentFeature(g, false);
      if (f.ok()) enrolled.push_back({who, *f});
    }
    auto clf = TrainIdentityClassifier(*id, enrolled);
    classifiers.push_back(clf.ok() ? std::move(*clf) : nullptr);
    pipelines.push_back(std::move(*p));
  }

  std::ostringstream md;
  md << "## Speed (rubi-faces-bench)\n\nCommand:\n\n```\n"
     << command << "\n```\n\n"
     << "640x480 frames: a grey canvas with 1-3 Yale scenes pasted on it (faces ~110 px). "
     << DetectorName(c.detector.kind) << " detector"
     << (c.detector.kind == DetectorKind::kTinyFaceDetector
             ? absl::StrFormat(" (input %d)", c.detector.tiny_input_size)
             : std::string())
     << ", " << IdentityPipelineName(c.identity) << " identity with a 3-person classifier, "
     << "expressions on; one thread (" << threads << " OpenCV thread(s) for the opencv backend), "
     << "one Analyze call at a time; the backends take turns frame by frame; median of "
     << iterations << " frames after 3 warm-up frames. Identity = crop + descriptor + "
     << "classifier.\n\n"
     << "| backend | faces | found | detect ms | landmarks ms | identity ms | expression ms | "
        "total ms | min total ms | frames/s |\n|---|---|---|---|---|---|---|---|---|---|\n";
  for (int n = 1; n <= 3; ++n) {
    const cv::Mat frame = tools::BenchFrame(yale, n);
    if (frame.empty()) {
      std::fprintf(stderr, "Yale images not found under %s\n", yale.string().c_str());
      return 1;
    }
    struct Series {
      std::vector<double> det, lm, idt, ex, total;
      size_t found = 0;
    };
    std::vector<Series> series(backends.size());
    for (int i = 0; i < iterations + 3; ++i) {
      for (size_t b = 0; b < backends.size(); ++b) {
        const auto t0 = std::chrono::steady_clock::now();
        auto r = pipelines[b]->Analyze(frame, classifiers[b].get());
        const double ms =
            std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0)
                .count();
        if (!r.ok()) {
          std::fprintf(stderr, "%s\n", r.status().ToString().c_str());
          return 1;
        }
        if (i < 3) continue;
        Series& s = series[b];
        s.found = r->faces.size();
        s.det.push_back(r->times.detect_ms), s.lm.push_back(r->times.landmarks_ms);
        s.idt.push_back(r->times.identity_ms), s.ex.push_back(r->times.expression_ms);
        s.total.push_back(ms);
      }
    }
    for (size_t b = 0; b < backends.size(); ++b) {
      Series& s = series[b];
      const double mean = std::accumulate(s.total.begin(), s.total.end(), 0.0) / s.total.size();
      const std::string row =
          absl::StrFormat("| %s | %d | %zu | %.1f | %.1f | %.1f | %.1f | %.1f | %.1f | %.1f |\n",
                          NetBackendName(backends[b]), n, s.found, Median(s.det), Median(s.lm),
                          Median(s.idt), Median(s.ex), Median(s.total),
                          *std::min_element(s.total.begin(), s.total.end()), 1000.0 / mean);
      md << row;
      std::printf("%s", row.c_str());
      std::fflush(stdout);
    }
  }
  md << "\nframes/s = 1000 / mean total ms of one thread (in-process, no decoding). Stage "
        "columns are medians; `min total` is the fastest frame, the best estimate of an "
        "uncontended core when other processes share the machine (load average at run time: "
     << LoadAverage() << ").\n";
  if (!out.empty() && !rubi::faces::tools::WriteResultsSection(out, "bench", md.str())) {
    std::fprintf(stderr, "cannot write %s\n", out.c_str());
    return 1;
  }
  return 0;
}
