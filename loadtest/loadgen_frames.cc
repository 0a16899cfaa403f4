#include "loadtest/loadgen_frames.h"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>

#include "absl/strings/ascii.h"
#include "absl/strings/str_format.h"

namespace rubi::loadgen {
namespace fs = std::filesystem;

absl::StatusOr<FrameSet> LoadFrames(const std::string& dir, int max_frames) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) {
    return absl::NotFoundError(absl::StrFormat("--frames-dir %s is not a directory", dir));
  }
  std::vector<fs::path> files;
  for (auto it = fs::recursive_directory_iterator(dir, ec); !ec && it != fs::end(it);
       it.increment(ec)) {
    if (!it->is_regular_file()) continue;
    const std::string ext = absl::AsciiStrToLower(it->path().extension().string());
    if (ext == ".jpg" || ext == ".jpeg" || ext == ".png" || ext == ".pgm" || ext == ".ppm" ||
        ext == ".bmp") {
      files.push_back(it->path());
    }
  }
  std::sort(files.begin(), files.end());
  if (files.empty()) {
    return absl::NotFoundError(absl::StrFormat(
        "--frames-dir %s holds no .jpg, .jpeg, .png, .pgm, .ppm or .bmp file", dir));
  }
  const size_t keep = std::min(files.size(), static_cast<size_t>(std::max(1, max_frames)));
  FrameSet set;
  int passed = 0, reencoded = 0;
  for (size_t i = 0; i < keep; ++i) {
    const fs::path& p = files[i * files.size() / keep];
    const std::string ext = absl::AsciiStrToLower(p.extension().string());
    if (ext == ".jpg" || ext == ".jpeg" || ext == ".png") {
      std::ifstream in(p, std::ios::binary);
      std::string bytes((std::istreambuf_iterator<char>(in)), {});
      if (bytes.empty()) continue;
      set.encoded.push_back(std::move(bytes));
      ++passed;
    } else {
      cv::Mat img = cv::imread(p.string(), cv::IMREAD_UNCHANGED);
      std::vector<uchar> png;
      if (img.empty() || !cv::imencode(".png", img, png)) continue;
      set.encoded.emplace_back(png.begin(), png.end());
      ++reencoded;
    }
  }
  if (set.encoded.empty()) {
    return absl::NotFoundError(
        absl::StrFormat("no image under --frames-dir %s could be read", dir));
  }
  set.source = absl::StrFormat(
      "%d images from %s (of %d found; %d JPEG/PNG sent as-is, %d PGM/PPM/BMP re-encoded as PNG)",
      set.encoded.size(), dir, files.size(), passed, reencoded);
  return set;
}

FrameSet SyntheticFrames(int count, uint64_t seed) {
  std::mt19937_64 rng(seed);
  cv::theRNG().state = seed == 0 ? 1 : seed;  // the noise repeats with the seed too
  std::uniform_int_distribution<int> x(80, 560), y(80, 400), r(40, 90), shade(60, 200);
  FrameSet set;
  for (int f = 0; f < std::max(1, count); ++f) {
    cv::Mat img(480, 640, CV_8UC3);
    for (int row = 0; row < img.rows; ++row) {
      img.row(row).setTo(cv::Scalar(90 + row / 6, 110 + row / 8, 130 + (f * 17) % 60));
    }
    const int faces = 1 + f % 3;
    for (int i = 0; i < faces; ++i) {
      const cv::Point c(x(rng), y(rng));
      const int rad = r(rng);
      const int skin = shade(rng);
      cv::ellipse(img, c, cv::Size(rad * 3 / 4, rad), 0, 0, 360,
                  cv::Scalar(skin * 0.7, skin * 0.8, skin), cv::FILLED);
      for (int side : {-1, 1}) {
        cv::circle(img, c + cv::Point(side * rad / 3, -rad / 4), rad / 9, cv::Scalar(30, 30, 30),
                   cv::FILLED);
      }
      cv::ellipse(img, c + cv::Point(0, rad / 2), cv::Size(rad / 3, rad / 8), 0, 0, 180,
                  cv::Scalar(40, 40, 120), 3);
    }
    cv::Mat noise(img.size(), img.type());
    cv::randn(noise, cv::Scalar::all(0), cv::Scalar::all(6));
    img += noise;
    std::vector<uchar> jpeg;
    cv::imencode(".jpg", img, jpeg, {cv::IMWRITE_JPEG_QUALITY, 85});
    set.encoded.emplace_back(jpeg.begin(), jpeg.end());
  }
  set.source = absl::StrFormat(
      "%d synthetic 640x480 JPEGs drawn in-process (no --frames-dir image found)", count);
  return set;
}

absl::StatusOr<FrameSet> ComposeScenes(const FrameSet& singles, int faces, int steps,
                                       int max_scenes) {
  if (faces < 2 || faces > 4 || steps < 2 || max_scenes < 1) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "scenes of %d faces over %d steps (want 2..4 faces, >= 2 steps)", faces, steps));
  }
  std::vector<cv::Mat> images;
  for (const std::string& bytes : singles.encoded) {
    const std::vector<uchar> buf(bytes.begin(), bytes.end());
    cv::Mat img = cv::imdecode(buf, cv::IMREAD_COLOR);
    if (!img.empty()) images.push_back(std::move(img));
  }
  if (static_cast<int>(images.size()) < faces) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "--faces-per-frame %d needs at least %d readable images, the frame set has %d", faces,
        faces, images.size()));
  }
  // Cell origins on the 640x480 canvas: two side by side, three as two over one, four 2x2.
  static const std::vector<std::vector<cv::Point>> kCells = {
      {{0, 120}, {320, 120}},
      {{0, 0}, {320, 0}, {160, 240}},
      {{0, 0}, {320, 0}, {0, 240}, {320, 240}}};
  const std::vector<cv::Point>& cells = kCells[static_cast<size_t>(faces - 2)];
  const cv::Size cell(300, 220);  // 320x240 minus room for the drift
  const int scenes = std::min(max_scenes, static_cast<int>(images.size()) / faces);
  FrameSet set;
  set.scene_frames = steps;
  for (int k = 0; k < scenes; ++k) {
    std::vector<cv::Mat> fitted;
    for (int i = 0; i < faces; ++i) {
      const cv::Mat& img = images[static_cast<size_t>(k * faces + i)];
      const double scale = std::min(static_cast<double>(cell.width) / img.cols,
                                    static_cast<double>(cell.height) / img.rows);
      cv::Mat resized;
      cv::resize(img, resized,
                 cv::Size(std::max(1, static_cast<int>(img.cols * scale)),
                          std::max(1, static_cast<int>(img.rows * scale))),
                 0, 0, cv::INTER_AREA);
      fitted.push_back(std::move(resized));
    }
    for (int j = 0; j < steps; ++j) {
      const int d = j <= steps / 2 ? j : steps - j;  // 0 .. steps/2 .. 1: out and back
      const int dx = std::min(d, 320 - cell.width), dy = std::min(d / 2, 240 - cell.height);
      cv::Mat canvas(480, 640, CV_8UC3, cv::Scalar(120, 120, 120));
      for (int i = 0; i < faces; ++i) {
        const cv::Mat& f = fitted[static_cast<size_t>(i)];
        f.copyTo(canvas(cv::Rect(cells[static_cast<size_t>(i)] + cv::Point(dx, dy), f.size())));
      }
      std::vector<uchar> jpeg;
      cv::imencode(".jpg", canvas, jpeg, {cv::IMWRITE_JPEG_QUALITY, 90});
      set.encoded.emplace_back(jpeg.begin(), jpeg.end());
    }
  }
  set.source = absl::StrFormat(
      "%d scenes x %d frames of %d faces on 640x480 (drifting up to %d px and back), composed "
      "from %s",
      scenes, steps, faces, std::min(steps / 2, 20), singles.source);
  return set;
}

}  // namespace rubi::loadgen
