#include "models/faces/face_geometry.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>

#include "absl/strings/str_cat.h"

namespace rubi::faces {
namespace {

cv::Point2f Mean(const std::vector<cv::Point2f>& p, int from, int to) {
  cv::Point2f s(0, 0);
  for (int i = from; i < to; ++i) s += p[i];
  return s * (1.0f / static_cast<float>(to - from));
}

}  // namespace

cv::Rect ClipBoxToImage(const cv::Rect2f& box, const cv::Size& image) {
  const float x = std::max(box.x, 0.0f), y = std::max(box.y, 0.0f);
  const float w = std::min(box.x + box.width - x, image.width - x);
  const float h = std::min(box.y + box.height - y, image.height - y);
  if (!(w > 0) || !(h > 0)) return cv::Rect();
  // Box.floor() floors every field independently.
  cv::Rect r(static_cast<int>(std::floor(x)), static_cast<int>(std::floor(y)),
             static_cast<int>(std::floor(w)), static_cast<int>(std::floor(h)));
  return r & cv::Rect(0, 0, image.width, image.height);
}

cv::Mat CropBox(const cv::Mat& image, const cv::Rect2f& box) {
  const cv::Rect r = ClipBoxToImage(box, image.size());
  if (r.empty()) return cv::Mat();
  return image(r);
}

absl::StatusOr<std::vector<cv::Point2f>> LandmarksInFrame(FaceLandmark68Net& net,
                                                          const cv::Mat& image,
                                                          const cv::Rect2f& box) {
  const cv::Rect r = ClipBoxToImage(box, image.size());
  if (r.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat("face box (", box.x, ", ", box.y, ", ", box.width, " x ", box.height,
                     ") lies outside the ", image.cols, "x", image.rows, " image"));
  }
  auto pts = net.RunBgr(image(r));
  if (!pts.ok()) return pts.status();
  std::vector<cv::Point2f> out(pts->size());
  for (size_t i = 0; i < pts->size(); ++i) {
    out[i] = (*pts)[i] + cv::Point2f(static_cast<float>(r.x), static_cast<float>(r.y));
  }
  return out;
}

FaceRefPoints RefPoints(const std::vector<cv::Point2f>& p) {
  return {Mean(p, 36, 42), Mean(p, 42, 48), Mean(p, 48, 68)};
}

cv::Rect2f DlibAlignBox(const std::vector<cv::Point2f>& p) {
  const FaceRefPoints r = RefPoints(p);
  const auto dist = [](cv::Point2f a, cv::Point2f b) { return std::hypot(a.x - b.x, a.y - b.y); };
  const float eye_to_mouth = (dist(r.mouth, r.left_eye) + dist(r.mouth, r.right_eye)) / 2;
  const float size = std::floor(eye_to_mouth / 0.45f);
  const cv::Point2f c = (r.left_eye + r.right_eye + r.mouth) * (1.0f / 3.0f);
  const float x = std::floor(std::max(0.0f, c.x - 0.5f * size));
  const float y = std::floor(std::max(0.0f, c.y - 0.43f * size));
  return cv::Rect2f(x, y, size, size);
}

cv::Rect2f MinBboxAlignBox(const std::vector<cv::Point2f>& p, float padding) {
  float x0 = p[0].x, y0 = p[0].y, x1 = p[0].x, y1 = p[0].y;
  for (const cv::Point2f& q : p) {
    x0 = std::min(x0, q.x), y0 = std::min(y0, q.y);
    x1 = std::max(x1, q.x), y1 = std::max(y1, q.y);
  }
  const float w = x1 - x0, h = y1 - y0, px = w * padding, py = h * padding;
  return cv::Rect2f(x0 - px / 2, y0 - py / 2, w + px, h + py);
}

cv::Mat AlignmentTransform(const std::vector<cv::Point2f>& p, int size) {
  const FaceRefPoints r = RefPoints(p);
  const auto dist = [](cv::Point2f a, cv::Point2f b) { return std::hypot(a.x - b.x, a.y - b.y); };
  const double eye_to_mouth = (dist(r.mouth, r.left_eye) + dist(r.mouth, r.right_eye)) / 2;
  const double box = std::max(1.0, eye_to_mouth / 0.45);  // the dlib box side, frame pixels
  const double scale = size / box;
  // Rotate so the line between the eye centres is horizontal (left eye is on the image left).
  const double angle = std::atan2(r.right_eye.y - r.left_eye.y, r.right_eye.x - r.left_eye.x);
  const double c = std::cos(-angle) * scale, s = std::sin(-angle) * scale;
  const cv::Point2f ref = (r.left_eye + r.right_eye + r.mouth) * (1.0f / 3.0f);
  // x' = c*x - s*y + tx puts `ref` at (0.5, 0.43) of the output, as in DlibAlignBox.
  const double tx = 0.5 * size - (c * ref.x - s * ref.y);
  const double ty = 0.43 * size - (s * ref.x + c * ref.y);
  return (cv::Mat_<double>(2, 3) << c, -s, tx, s, c, ty);
}

cv::Mat AlignFace(const cv::Mat& image, const std::vector<cv::Point2f>& p, int size,
                  bool replicate_border) {
  cv::Mat out;
  cv::warpAffine(image, out, AlignmentTransform(p, size), cv::Size(size, size), cv::INTER_LINEAR,
                 replicate_border ? cv::BORDER_REPLICATE : cv::BORDER_CONSTANT, cv::Scalar::all(0));
  return out;
}

}  // namespace rubi::faces
