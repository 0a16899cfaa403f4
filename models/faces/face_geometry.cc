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

namespace {

absl::Status OutsideImage(const cv::Rect2f& box, const cv::Mat& image) {
  return absl::InvalidArgumentError(absl::StrCat("face box (", box.x, ", ", box.y, ", ", box.width,
                                                 " x ", box.height, ") lies outside the ",
                                                 image.cols, "x", image.rows, " image"));
}

// extendWithFaceLandmarks shifts the crop's points by the detection box's own corner
// (detection.box, neither clipped nor floored), not by the corner of the crop the net saw.
std::vector<cv::Point2f> ShiftByBox(const FaceLandmark68Net::Points& pts, const cv::Rect2f& box) {
  std::vector<cv::Point2f> out(pts.size());
  for (size_t i = 0; i < pts.size(); ++i) {
    out[i] = cv::Point2f(static_cast<float>(static_cast<double>(pts[i].x) + box.x),
                         static_cast<float>(static_cast<double>(pts[i].y) + box.y));
  }
  return out;
}

}  // namespace

absl::StatusOr<std::vector<cv::Point2f>> LandmarksInFrame(FaceLandmark68Net& net,
                                                          const cv::Mat& image,
                                                          const cv::Rect2f& box) {
  const cv::Rect r = ClipBoxToImage(box, image.size());
  if (r.empty()) return OutsideImage(box, image);
  auto pts = net.RunBgr(image(r));
  if (!pts.ok()) return pts.status();
  return ShiftByBox(*pts, box);
}

absl::StatusOr<std::vector<std::vector<cv::Point2f>>> LandmarksInFrameBatch(
    FaceLandmark68Net& net, const cv::Mat& image, const std::vector<cv::Rect2f>& boxes) {
  std::vector<cv::Mat> crops;
  crops.reserve(boxes.size());
  for (const cv::Rect2f& box : boxes) {
    const cv::Rect r = ClipBoxToImage(box, image.size());
    if (r.empty()) return OutsideImage(box, image);
    crops.push_back(image(r));
  }
  auto pts = net.RunBgrBatch(crops);
  if (!pts.ok()) return pts.status();
  std::vector<std::vector<cv::Point2f>> out;
  out.reserve(boxes.size());
  for (size_t i = 0; i < boxes.size(); ++i) out.push_back(ShiftByBox((*pts)[i], boxes[i]));
  return out;
}

namespace {

struct PointD {
  double x, y;
};

// getCenterPoint: the sum of the points, then divided by their number (in double, as JS).
PointD CenterD(const std::vector<cv::Point2f>& p, int from, int to) {
  double x = 0, y = 0;
  for (int i = from; i < to; ++i) x += p[i].x, y += p[i].y;
  return {x / (to - from), y / (to - from)};
}

}  // namespace

FaceRefPoints RefPoints(const std::vector<cv::Point2f>& p) {
  return {Mean(p, 36, 42), Mean(p, 42, 48), Mean(p, 48, 68)};
}

cv::Rect2f DlibAlignBox(const std::vector<cv::Point2f>& p, cv::Size landmark_crop) {
  const PointD l = CenterD(p, 36, 42), r = CenterD(p, 42, 48), m = CenterD(p, 48, 68);
  const auto to_mouth = [&](PointD a) {
    return std::sqrt((m.x - a.x) * (m.x - a.x) + (m.y - a.y) * (m.y - a.y));
  };
  const double eye_to_mouth = (to_mouth(l) + to_mouth(r)) / 2;
  const double size = std::floor(eye_to_mouth / 0.45);
  const double cx = (l.x + r.x + m.x) / 3, cy = (l.y + r.y + m.y) / 3;
  const double x = std::floor(std::max(0.0, cx - 0.5 * size));
  const double y = std::floor(std::max(0.0, cy - 0.43 * size));
  // alignDlib's Rect(x, y, min(size, imageWidth + x), ...), where the landmarks' "image" is the
  // crop the landmark net ran on.
  double w = size, h = size;
  if (landmark_crop.width > 0) w = std::min(size, landmark_crop.width + x);
  if (landmark_crop.height > 0) h = std::min(size, landmark_crop.height + y);
  return cv::Rect2f(static_cast<float>(x), static_cast<float>(y), static_cast<float>(w),
                    static_cast<float>(h));
}

cv::Rect2f MinBboxAlignBox(const std::vector<cv::Point2f>& p, float padding) {
  // minBbox: the minima start at +infinity, the maxima at 0.
  double x0 = INFINITY, y0 = INFINITY, x1 = 0, y1 = 0;
  for (const cv::Point2f& q : p) {
    x0 = std::min<double>(x0, q.x), y0 = std::min<double>(y0, q.y);
    x1 = std::max<double>(x1, q.x), y1 = std::max<double>(y1, q.y);
  }
  const double w = x1 - x0, h = y1 - y0, px = w * padding, py = h * padding;
  return cv::Rect2f(static_cast<float>(x0 - px / 2), static_cast<float>(y0 - py / 2),
                    static_cast<float>(w + px), static_cast<float>(h + py));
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
