#include "models/faces/preprocess.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"

namespace rubi::faces {

absl::StatusOr<cv::Mat> ToRgbFloat(const cv::Mat& image) {
  if (image.empty()) return absl::InvalidArgumentError("image is empty (0 x 0)");
  cv::Mat rgb;
  switch (image.type()) {
    case CV_8UC3:
      cv::cvtColor(image, rgb, cv::COLOR_BGR2RGB);
      break;
    case CV_8UC1:
      cv::cvtColor(image, rgb, cv::COLOR_GRAY2RGB);
      break;
    case CV_8UC4:
      cv::cvtColor(image, rgb, cv::COLOR_BGRA2RGB);
      break;
    default:
      return absl::InvalidArgumentError(
          absl::StrCat("image must be 8-bit with 1, 3 or 4 channels; got OpenCV type ",
                       image.type(), " with ", image.channels(), " channels"));
  }
  cv::Mat out;
  rgb.convertTo(out, CV_32FC3);
  return out;
}

cv::Mat PadToSquare(const cv::Mat& rgb, bool center) {
  const int h = rgb.rows, w = rgb.cols;
  if (h == w) return rgb;
  const int diff = std::abs(h - w);
  const int after = center ? static_cast<int>(std::floor(diff * 0.5 + 0.5)) : diff;
  const int before = diff - after;
  cv::Mat out;
  if (h > w) {
    cv::copyMakeBorder(rgb, out, 0, 0, before, after, cv::BORDER_CONSTANT, cv::Scalar::all(0));
  } else {
    cv::copyMakeBorder(rgb, out, before, after, 0, 0, cv::BORDER_CONSTANT, cv::Scalar::all(0));
  }
  return out;
}

cv::Mat ResizeBilinearTf(const cv::Mat& rgb, int size) {
  CV_Assert(rgb.type() == CV_32FC3);
  cv::Mat out(size, size, CV_32FC3);
  const float sy = static_cast<float>(rgb.rows) / static_cast<float>(size);
  const float sx = static_cast<float>(rgb.cols) / static_cast<float>(size);
  for (int y = 0; y < size; ++y) {
    const float fy = static_cast<float>(y) * sy;
    const int y0 = static_cast<int>(std::floor(fy));
    const int y1 = std::min(y0 + 1, rgb.rows - 1);
    const float dy = fy - static_cast<float>(y0);
    const cv::Vec3f* r0 = rgb.ptr<cv::Vec3f>(y0);
    const cv::Vec3f* r1 = rgb.ptr<cv::Vec3f>(y1);
    cv::Vec3f* o = out.ptr<cv::Vec3f>(y);
    for (int x = 0; x < size; ++x) {
      const float fx = static_cast<float>(x) * sx;
      const int x0 = static_cast<int>(std::floor(fx));
      const int x1 = std::min(x0 + 1, rgb.cols - 1);
      const float dx = fx - static_cast<float>(x0);
      for (int c = 0; c < 3; ++c) {
        const float top = r0[x0][c] + (r0[x1][c] - r0[x0][c]) * dx;
        const float bottom = r1[x0][c] + (r1[x1][c] - r1[x0][c]) * dx;
        o[x][c] = top + (bottom - top) * dy;
      }
    }
  }
  return out;
}

namespace {

// Source coordinate pair and weight of one output coordinate of ResizeBilinearTf.
struct Tap {
  int i0, i1;
  float d;
};

std::vector<Tap> Taps(int in, int out) {
  std::vector<Tap> taps(out);
  const float scale = static_cast<float>(in) / static_cast<float>(out);
  for (int i = 0; i < out; ++i) {
    const float f = static_cast<float>(i) * scale;
    const int i0 = static_cast<int>(std::floor(f));
    taps[i] = {i0, std::min(i0 + 1, in - 1), f - static_cast<float>(i0)};
  }
  return taps;
}

}  // namespace

absl::StatusOr<cv::Mat> PrepareSquareInput(const cv::Mat& image, int size, bool center) {
  const int h = image.rows, w = image.cols, side = std::max(h, w);
  if (image.empty() || side == size) {
    auto rgb = ToRgbFloat(image);
    if (!rgb.ok()) return rgb.status();
    return PadToSquare(*rgb, center);
  }
  const int channels = image.channels();
  if (image.depth() != CV_8U || (channels != 1 && channels != 3 && channels != 4)) {
    return ToRgbFloat(image).status();  // its message names the type
  }
  // The same arithmetic as ToRgbFloat + PadToSquare + ResizeBilinearTf (bit for bit: every
  // operand is the same float), reading the 8-bit image in place instead of materialising a
  // float copy and a padded square - for a 640x480 frame that is ~9 MB of memory traffic saved.
  const int diff = std::abs(h - w);
  const int before = diff - (center ? static_cast<int>(std::floor(diff * 0.5 + 0.5)) : diff);
  const int top = h < w ? before : 0, left = w < h ? before : 0;
  const std::vector<Tap> taps = Taps(side, size);
  // RGB offsets into a source pixel (grey: all three read the one channel).
  const int ch[3] = {channels >= 3 ? 2 : 0, channels >= 3 ? 1 : 0, 0};
  cv::Mat out(size, size, CV_32FC3);
  for (int y = 0; y < size; ++y) {
    const int sy0 = taps[y].i0 - top, sy1 = taps[y].i1 - top;
    const uchar* r0 = sy0 >= 0 && sy0 < h ? image.ptr<uchar>(sy0) : nullptr;
    const uchar* r1 = sy1 >= 0 && sy1 < h ? image.ptr<uchar>(sy1) : nullptr;
    const float dy = taps[y].d;
    float* o = out.ptr<float>(y);
    for (int x = 0; x < size; ++x) {
      const int sx0 = taps[x].i0 - left, sx1 = taps[x].i1 - left;
      const bool in0 = sx0 >= 0 && sx0 < w, in1 = sx1 >= 0 && sx1 < w;
      const float dx = taps[x].d;
      for (int c = 0; c < 3; ++c) {
        auto at = [&](const uchar* row, bool in, int sx) {
          return row != nullptr && in ? static_cast<float>(row[sx * channels + ch[c]]) : 0.0f;
        };
        const float a = at(r0, in0, sx0), b = at(r0, in1, sx1);
        const float e = at(r1, in0, sx0), f = at(r1, in1, sx1);
        const float upper = a + (b - a) * dx;
        const float lower = e + (f - e) * dx;
        o[x * 3 + c] = upper + (lower - upper) * dy;
      }
    }
  }
  return out;
}

cv::Mat ToNchwBlob(const cv::Mat& rgb, const std::array<float, 3>& mean, float divisor) {
  CV_Assert(rgb.type() == CV_32FC3);
  const cv::Mat dense = rgb.isContinuous() ? rgb : rgb.clone();
  const int h = dense.rows, w = dense.cols;
  cv::Mat blob({1, 3, h, w}, CV_32F);
  float* dst = blob.ptr<float>();
  const float* src = dense.ptr<float>();
  const size_t plane = static_cast<size_t>(h) * w;
  for (size_t i = 0; i < plane; ++i) {
    for (int c = 0; c < 3; ++c) dst[c * plane + i] = (src[i * 3 + c] - mean[c]) / divisor;
  }
  return blob;
}

}  // namespace rubi::faces
