// The benchmark frames every face speed tool uses, so their figures are about
// the same pixels: a 640x480 grey canvas with `n` (1..3) Yale scenes (320x243,
// one face each) at fixed places. Empty when a Yale file is missing.
#ifndef RUBI_MODELS_FACES_TOOLS_BENCH_FRAMES_H_
#define RUBI_MODELS_FACES_TOOLS_BENCH_FRAMES_H_

#include <filesystem>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>

namespace rubi::faces::tools {

inline cv::Mat BenchFrame(const std::filesystem::path& yale, int n) {
  static const char* kScene[] = {"subject02.normal", "subject05.happy", "subject09.surprised"};
  static const cv::Point kAt[] = {{0, 0}, {320, 0}, {160, 237}};
  cv::Mat canvas(480, 640, CV_8UC3, cv::Scalar(120, 120, 120));
  for (int i = 0; i < n; ++i) {
    cv::Mat g = cv::imread((yale / (std::string(kScene[i]) + ".png")).string(), cv::IMREAD_COLOR);
    if (g.empty()) return cv::Mat();
    g.copyTo(canvas(cv::Rect(kAt[i], g.size())));
  }
  return canvas;
}

}  // namespace rubi::faces::tools

#endif  // RUBI_MODELS_FACES_TOOLS_BENCH_FRAMES_H_
