// rubi-bench-fairness: is a small-frame robot still served promptly while
// another client floods rubid with big frames? Against a running rubid
// (face services on), in one run: a robot client sends small frames one at
// a time, alone and then with a flooding client on its own connection, the
// two phases alternating --rounds times (loadtest/fairness.h). Prints both
// p99s and their ratio; the goal (issue 11) is a ratio <= 2.
//
//   build/server/rubid --store /tmp/fair.db &
//   build/loadtest/rubi-bench-fairness --target 127.0.0.1:50051
//
// Frames write sightings into the target's store (classroom
// "fairness-bench"): aim it at a test rubid.
#include <cstdio>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "CLI/CLI.hpp"
#include "loadtest/fairness.h"

int main(int argc, char** argv) {
  CLI::App app{"rubi-bench-fairness: a small-frame client's p99 alone vs while another floods"};
  rubi::loadgen::FairnessOptions o;
  std::string image = "var/models/face-api-demo/sample1.jpg";
  double scale = 0.25;
  int timeout_s = 30;
  app.add_option("--target", o.target, "rubid host:port")->capture_default_str();
  app.add_option("--image", image, "the big frame (the small one is it scaled by --scale)")
      ->check(CLI::ExistingFile)
      ->capture_default_str();
  app.add_option("--scale", scale, "small frame = big frame scaled by this")
      ->check(CLI::Range(0.05, 1.0))
      ->capture_default_str();
  app.add_option("--samples", o.samples, "robot frames per phase and round")
      ->check(CLI::Range(5, 10000))
      ->capture_default_str();
  app.add_option("--rounds", o.rounds, "solo/flooded phase pairs")
      ->check(CLI::Range(1, 100))
      ->capture_default_str();
  app.add_option("--flood", o.flood_calls, "big-frame calls the flooding client keeps in flight")
      ->check(CLI::Range(1, 256))
      ->capture_default_str();
  app.add_option("--timeout", timeout_s, "per-call deadline, seconds")->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  o.call_timeout = std::chrono::seconds(timeout_s);

  cv::Mat big = cv::imread(image);
  if (big.empty()) {
    std::fprintf(stderr, "cannot decode %s\n", image.c_str());
    return 2;
  }
  cv::Mat small;
  cv::resize(big, small, cv::Size(), scale, scale, cv::INTER_AREA);
  std::vector<uchar> jpeg;
  cv::imencode(".jpg", small, jpeg);
  std::ifstream in(image, std::ios::binary);
  o.big_image.assign(std::istreambuf_iterator<char>(in), {});
  o.small_image.assign(jpeg.begin(), jpeg.end());

  std::printf(
      "small frame %dx%d (%zu bytes), big frame %dx%d (%zu bytes); %d samples x %d rounds, "
      "flood %d in flight\n",
      small.cols, small.rows, o.small_image.size(), big.cols, big.rows, o.big_image.size(),
      o.samples, o.rounds, o.flood_calls);
  rubi::loadgen::FairnessResult r = rubi::loadgen::MeasureFairness(o);
  std::printf("robot p50 solo %.1f ms, flooded %.1f ms\n", r.solo_p50_ms, r.flooded_p50_ms);
  std::printf("robot p99 solo %.1f ms, flooded %.1f ms, ratio %.2f (goal <= 2)\n", r.solo_p99_ms,
              r.flooded_p99_ms, r.ratio);
  std::printf("robot frames %d, flood frames answered %d, errors %d%s%s\n", r.robot_frames,
              r.flood_frames, r.errors, r.errors ? ": " : "", r.first_error.c_str());
  return r.errors == 0 ? 0 : 1;
}
