// rubi-faces-scaling: two speed questions of the in-process face pipeline, each answered by
// ratios measured in one run, in alternating slices so that background load hits both sides:
//   1. workers: frames/s of one pipeline (workers = 2) driven by 2 threads (as two open streams
//      are) vs by 1 thread - goal >= 1.7x on a 2-core box;
//   2. batching: each per-face net (landmarks, descriptor, expressions) on a frame's N face crops
//      as one batch (RunBgrBatch) vs one crop at a time (RunBgr), and Analyze on one thread with
//      PipelineConfig::batch_faces off (the default) vs on.
// Frames: the benchmark frames (bench_frames.h; 640x480, 1-3 Yale faces). Prints Markdown.
//   rubi-faces-scaling --shared ../shared --faceapi var/models/face-api
#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <opencv2/core.hpp>
#include <string>
#include <thread>
#include <vector>

#include "models/faces/face_geometry.h"
#include "models/faces/faceapi_nets.h"
#include "models/faces/pipeline.h"
#include "models/faces/tools/bench_frames.h"

namespace {

namespace fs = std::filesystem;
using namespace rubi::faces;  // NOLINT: a tool's main file
using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

std::string LoadAverage() {
  std::ifstream in("/proc/loadavg");
  std::string one;
  in >> one;
  return one.empty() ? "unknown" : one;
}

// `threads` threads each analyse `frames` frames; returns frames/s over the wall time.
double Throughput(FacePipeline& p, const cv::Mat& frame, int threads, int frames) {
  const auto t0 = Clock::now();
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t) {
    pool.emplace_back([&] {
      for (int i = 0; i < frames; ++i) {
        auto r = p.Analyze(frame, nullptr);
        if (!r.ok()) std::fprintf(stderr, "Analyze: %s\n", r.status().ToString().c_str());
      }
    });
  }
  for (std::thread& t : pool) t.join();
  return threads * frames / Seconds(t0);
}

template <typename Fn>
double TimeMs(Fn fn, int reps) {
  const auto t0 = Clock::now();
  for (int i = 0; i < reps; ++i) fn();
  return Seconds(t0) * 1000.0 / reps;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app("Face pipeline: 2 workers vs 1, batched vs one-by-one per-face nets (and Analyze)");
  std::string shared = "../shared", faceapi = "var/models/face-api";
  int slices = 5, frames = 10, faces = 3, reps = 10;
  app.add_option("--shared", shared, "shared folder (data/faces/yale/png)");
  app.add_option("--faceapi", faceapi, "face-api weights directory");
  app.add_option("--slices", slices, "alternating slices")->check(CLI::Range(1, 100));
  app.add_option("--frames", frames, "frames per thread and slice")->check(CLI::Range(1, 10000));
  app.add_option("--faces", faces, "faces per frame (1-3)")->check(CLI::Range(1, 3));
  app.add_option("--reps", reps, "net runs per side and slice")->check(CLI::Range(1, 10000));
  CLI11_PARSE(app, argc, argv);
  std::string command = "rubi-faces-scaling";
  for (int i = 1; i < argc; ++i) command += std::string(" ") + argv[i];
  cv::setNumThreads(1);
  const std::string load_before = LoadAverage();

  const cv::Mat frame =
      rubi::faces::tools::BenchFrame(fs::path(shared) / "data/faces/yale/png", faces);
  if (frame.empty())
    return std::fprintf(stderr, "Yale PNGs not found under %s\n", shared.c_str()), 1;
  PipelineConfig c;
  c.detector.kind = DetectorKind::kTinyFaceDetector;
  c.detector.faceapi_dir = faceapi;
  c.workers = 2;
  auto pipeline = FacePipeline::Create(c);
  if (!pipeline.ok()) {
    return std::fprintf(stderr, "%s\n", pipeline.status().ToString().c_str()), 1;
  }
  PipelineConfig cb = c;  // the same with a frame's faces batched through each per-face net
  cb.batch_faces = true;
  cb.workers = 1;
  auto batched = FacePipeline::Create(cb);
  if (!batched.ok()) return std::fprintf(stderr, "%s\n", batched.status().ToString().c_str()), 1;
  auto lm = FaceLandmark68Net::Create(faceapi);
  auto rec = FaceRecognitionNet::Create(faceapi);
  auto ex = FaceExpressionNet::Create(faceapi);
  if (!lm.ok() || !rec.ok() || !ex.ok()) return std::fprintf(stderr, "nets failed to load\n"), 1;

  // The crops Analyze feeds each net for this frame.
  auto first = (*pipeline)->Analyze(frame, nullptr);
  if (!first.ok()) return std::fprintf(stderr, "%s\n", first.status().ToString().c_str()), 1;
  std::vector<cv::Mat> lm_crops, rec_crops, ex_crops;
  for (const AnalyzedFace& f : first->faces) {
    const cv::Rect r = ClipBoxToImage(f.detection.box, frame.size());
    lm_crops.push_back(frame(r));
    rec_crops.push_back(CropBox(frame, DlibAlignBox(f.landmarks, r.size())));
    ex_crops.push_back(CropBox(frame, MinBboxAlignBox(f.landmarks)));
  }
  const int n = static_cast<int>(first->faces.size());

  double one = 0, two = 0, one_batched = 0;
  double lm1 = 0, lmb = 0, rec1 = 0, recb = 0, ex1 = 0, exb = 0;
  Throughput(**pipeline, frame, 2, 2);  // warm-up: both net sets
  Throughput(**batched, frame, 1, 2);   // and every batch size
  for (int s = 0; s < slices; ++s) {
    one += Throughput(**pipeline, frame, 1, frames) / slices;
    two += Throughput(**pipeline, frame, 2, frames) / slices;
    one_batched += Throughput(**batched, frame, 1, frames) / slices;
    lm1 += TimeMs(
        [&] {
          for (const cv::Mat& m : lm_crops) (void)(*lm)->RunBgr(m);
        },
        reps);
    lmb += TimeMs([&] { (void)(*lm)->RunBgrBatch(lm_crops); }, reps);
    rec1 += TimeMs(
        [&] {
          for (const cv::Mat& m : rec_crops) (void)(*rec)->RunBgr(m);
        },
        reps);
    recb += TimeMs([&] { (void)(*rec)->RunBgrBatch(rec_crops); }, reps);
    ex1 += TimeMs(
        [&] {
          for (const cv::Mat& m : ex_crops) (void)(*ex)->RunBgr(m);
        },
        reps);
    exb += TimeMs([&] { (void)(*ex)->RunBgrBatch(ex_crops); }, reps);
  }
  std::printf("Command: `%s` (load average %s before, %s after; %u hardware threads)\n\n",
              command.c_str(), load_before.c_str(), LoadAverage().c_str(),
              std::thread::hardware_concurrency());
  std::printf(
      "| %d-face frame | 1 thread frames/s | 2 threads frames/s | ratio |\n|---|---|---|---|\n", n);
  std::printf("| Analyze, pipeline workers = 2 | %.1f | %.1f | %.2fx |\n\n", one, two, two / one);
  std::printf(
      "| %d-face frame, 1 thread | faces one by one (default) frames/s | batched frames/s | "
      "one by one vs batched |\n|---|---|---|---|\n",
      n);
  std::printf("| Analyze | %.1f | %.1f | %.2fx |\n\n", one, one_batched, one / one_batched);
  std::printf("| net, %d crops | one by one ms | batched ms | speed-up |\n|---|---|---|---|\n", n);
  std::printf("| landmarks | %.2f | %.2f | %.2fx |\n", lm1 / slices, lmb / slices, lm1 / lmb);
  std::printf("| descriptor | %.2f | %.2f | %.2fx |\n", rec1 / slices, recb / slices, rec1 / recb);
  std::printf("| expressions | %.2f | %.2f | %.2fx |\n", ex1 / slices, exb / slices, ex1 / exb);
  return 0;
}
