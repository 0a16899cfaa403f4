// faceapi-bench: one-forward-pass latency of each native face-api net (median over N runs after a
// warm-up), single-threaded unless --threads says otherwise. Prints facts, asserts nothing.
//   faceapi-bench --models var/models/face-api [--iterations 20] [--threads 1]
#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <functional>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "models/faces/faceapi_nets.h"

namespace {

using rubi::faces::FaceExpressionNet;
using rubi::faces::FaceLandmark68Net;
using rubi::faces::FaceRecognitionNet;
using rubi::faces::SsdMobilenetV1;
using rubi::faces::TinyFaceDetector;

cv::Mat Input(int size) {
  cv::Mat m(size, size, CV_32FC3);
  cv::randu(m, 0.0f, 255.0f);
  return m;
}

void Time(const std::string& name, int iterations, const std::function<bool()>& run) {
  if (!run()) {
    std::printf("%-22s failed\n", name.c_str());
    return;
  }
  std::vector<double> ms;
  for (int i = 0; i < iterations; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    run();
    ms.push_back(
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
  }
  std::sort(ms.begin(), ms.end());
  std::printf("%-22s median %7.2f ms  min %7.2f ms\n", name.c_str(), ms[ms.size() / 2], ms[0]);
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app("Latency of one forward pass per face-api net");
  std::string models = "var/models/face-api";
  int iterations = 20;
  int threads = 1;
  app.add_option("--models", models, "directory with the face-api weight manifests");
  app.add_option("--iterations", iterations, "timed runs per net")->check(CLI::Range(1, 10000));
  app.add_option("--threads", threads, "cv::setNumThreads value")->check(CLI::Range(1, 64));
  CLI11_PARSE(app, argc, argv);
  cv::setNumThreads(threads);
  std::printf("threads %d, %d iterations\n", cv::getNumThreads(), iterations);

  auto expr = FaceExpressionNet::Create(models);
  auto lm = FaceLandmark68Net::Create(models, false);
  auto lm_tiny = FaceLandmark68Net::Create(models, true);
  auto rec = FaceRecognitionNet::Create(models);
  auto tiny = TinyFaceDetector::Create(models);
  auto tiny224 = TinyFaceDetector::Create(models, {224, 0.5f, 0.4f});
  auto ssd = SsdMobilenetV1::Create(models);
  for (const absl::Status& s : {expr.status(), lm.status(), lm_tiny.status(), rec.status(),
                                tiny.status(), tiny224.status(), ssd.status()}) {
    if (!s.ok()) {
      std::fprintf(stderr, "faceapi-bench: %s\n", s.ToString().c_str());
      return 1;
    }
  }
  const cv::Mat in112 = Input(112), in150 = Input(150), in416 = Input(416), in224 = Input(224),
                in512 = Input(512);
  Time("expression 112", iterations, [&] { return (*expr)->Run(in112).ok(); });
  Time("landmark68 112", iterations, [&] { return (*lm)->Run(in112).ok(); });
  Time("landmark68_tiny 112", iterations, [&] { return (*lm_tiny)->Run(in112).ok(); });
  Time("recognition 150", iterations, [&] { return (*rec)->Run(in150).ok(); });
  Time("tiny_detector 416", iterations, [&] { return (*tiny)->Detect(in416).ok(); });
  Time("tiny_detector 224", iterations, [&] { return (*tiny224)->Detect(in224).ok(); });
  Time("ssd_mobilenetv1 512", iterations, [&] { return (*ssd)->Detect(in512).ok(); });
  return 0;
}
