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

}  // namespace rubi::loadgen
