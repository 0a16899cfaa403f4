#include "models/faces/classic_features.h"

#include <cmath>
#include <opencv2/imgproc.hpp>

namespace rubi::faces {
namespace {

int Transitions(int code) {
  int t = 0;
  for (int i = 0; i < 8; ++i) t += ((code >> i) & 1) != ((code >> ((i + 1) % 8)) & 1);
  return t;
}

int PatchesAlong(int n) { return n < kClassicPatch ? 0 : (n - kClassicPatch) / kClassicStride + 1; }

}  // namespace

const std::array<uint8_t, 256>& UniformLbpTable() {
  static const std::array<uint8_t, 256> table = [] {
    std::array<uint8_t, 256> t{};
    int next = 0;
    for (int c = 0; c < 256; ++c) t[c] = Transitions(c) <= 2 ? next++ : kLbpBins - 1;
    return t;
  }();
  return table;
}

uint8_t LbpCode(const cv::Mat& g, int x, int y) {
  static constexpr int kDx[8] = {-1, 0, 1, 1, 1, 0, -1, -1};
  static constexpr int kDy[8] = {-1, -1, -1, 0, 1, 1, 1, 0};
  const uint8_t c = g.at<uint8_t>(y, x);
  uint8_t code = 0;
  for (int i = 0; i < 8; ++i) code |= (g.at<uint8_t>(y + kDy[i], x + kDx[i]) >= c) << i;
  return code;
}

cv::Mat UniformLbpImage(const cv::Mat& grey) {
  if (grey.rows < 3 || grey.cols < 3) return cv::Mat(0, 0, CV_8UC1);
  const auto& table = UniformLbpTable();
  cv::Mat out(grey.rows - 2, grey.cols - 2, CV_8UC1);
  for (int y = 1; y < grey.rows - 1; ++y) {
    uint8_t* o = out.ptr<uint8_t>(y - 1);
    for (int x = 1; x < grey.cols - 1; ++x) o[x - 1] = table[LbpCode(grey, x, y)];
  }
  return out;
}

std::array<float, kLbpBins> LbpHistogram(const cv::Mat& bins) {
  std::array<float, kLbpBins> h{};
  for (int y = 0; y < bins.rows; ++y) {
    const uint8_t* b = bins.ptr<uint8_t>(y);
    for (int x = 0; x < bins.cols; ++x) h[b[x]] += 1.0f;
  }
  return h;
}

std::vector<cv::Mat> GaussianPyramid(const cv::Mat& grey, int levels, double scale) {
  std::vector<cv::Mat> pyr{grey};
  // Anti-alias before each 1/scale shrink; sigma grows with how much is discarded.
  const double sigma = 0.5 * std::sqrt(scale * scale - 1.0) * 2.0;
  for (int l = 1; l < levels; ++l) {
    const cv::Mat& prev = pyr.back();
    const cv::Size size(static_cast<int>(std::lround(prev.cols / scale)),
                        static_cast<int>(std::lround(prev.rows / scale)));
    if (size.width < 3 || size.height < 3) break;
    cv::Mat blurred, small;
    cv::GaussianBlur(prev, blurred, cv::Size(0, 0), sigma, sigma, cv::BORDER_REPLICATE);
    cv::resize(blurred, small, size, 0, 0, cv::INTER_LINEAR);
    pyr.push_back(small);
  }
  return pyr;
}

int ClassicFeatureLength() {
  int n = 0;
  double side = kClassicFaceSize;
  for (int l = 0; l < kClassicLevels; ++l) {
    const int s = static_cast<int>(std::lround(side));
    n += PatchesAlong(s - 2) * PatchesAlong(s - 2);
    side = s / kClassicScale;
  }
  return n * kLbpBins;
}

std::vector<float> ClassicEmbed(const cv::Mat& aligned_face) {
  cv::Mat grey;
  if (aligned_face.channels() == 3) {
    cv::cvtColor(aligned_face, grey, cv::COLOR_BGR2GRAY);
  } else if (aligned_face.channels() == 4) {
    cv::cvtColor(aligned_face, grey, cv::COLOR_BGRA2GRAY);
  } else {
    grey = aligned_face;
  }
  if (grey.size() != cv::Size(kClassicFaceSize, kClassicFaceSize)) {
    cv::resize(grey, grey, cv::Size(kClassicFaceSize, kClassicFaceSize), 0, 0, cv::INTER_AREA);
  }
  // Equalising removes global lighting, which LBP alone handles only for monotone changes.
  cv::equalizeHist(grey, grey);
  std::vector<float> f;
  f.reserve(ClassicFeatureLength());
  for (const cv::Mat& level : GaussianPyramid(grey, kClassicLevels, kClassicScale)) {
    const cv::Mat bins = UniformLbpImage(level);
    const int nx = PatchesAlong(bins.cols), ny = PatchesAlong(bins.rows);
    for (int py = 0; py < ny; ++py) {
      for (int px = 0; px < nx; ++px) {
        const cv::Rect r(px * kClassicStride, py * kClassicStride, kClassicPatch, kClassicPatch);
        const auto h = LbpHistogram(bins(r));
        for (float v : h) f.push_back(std::sqrt(v / (kClassicPatch * kClassicPatch)));
      }
    }
  }
  double norm = 0;
  for (float v : f) norm += static_cast<double>(v) * v;
  norm = std::sqrt(norm);
  if (norm > 0) {
    for (float& v : f) v = static_cast<float>(v / norm);
  }
  return f;
}

}  // namespace rubi::faces
