// Face geometry between detection and the feature nets: the face crops the package
// @vladmandic/face-api 1.7.15 feeds its nets, and our own similarity alignment.
//
// Contract:
// - ClipBoxToImage replicates the package's Box.clipAtImageBorders + floor (extractFaces): the
//   crop every net sees is an integer rectangle inside the image; empty when nothing is left.
// - LandmarksInFrame runs the 68-point net on the clipped box crop (what
//   detectAllFaces().withFaceLandmarks() does) and returns the points in frame pixels the way the
//   package does: shifted by the detection box's corner (unclipped, unfloored), which is up to a
//   pixel off the corner of the crop the net saw (docs/faces.md, "Crops between stages").
// - DlibAlignBox is the package's landmarks.align(null, {useDlibAlignment: true}): an axis-aligned
//   square around the eye and mouth centres; its crop is what the package feeds the recognition
//   net. MinBboxAlignBox is align() with the default 20% padding: the crop the package feeds the
//   expression net after landmarks.
// - AlignFace is a similarity warp (rotation + uniform scale + shift) that puts the eyes level
//   and the eye/mouth centroid at the same place as the dlib box does: the rotated version of
//   DlibAlignBox, at `size` x `size` pixels. Out-of-image pixels are black (as the package's
//   zero padding) unless `replicate_border`.
#ifndef RUBI_MODELS_FACES_FACE_GEOMETRY_H_
#define RUBI_MODELS_FACES_FACE_GEOMETRY_H_

#include <opencv2/core.hpp>
#include <vector>

#include "absl/status/statusor.h"
#include "models/faces/faceapi_nets.h"

namespace rubi::faces {

cv::Rect ClipBoxToImage(const cv::Rect2f& box, const cv::Size& image);

// InvalidArgument when the clipped box is empty.
absl::StatusOr<std::vector<cv::Point2f>> LandmarksInFrame(FaceLandmark68Net& net,
                                                          const cv::Mat& image,
                                                          const cv::Rect2f& box);

// LandmarksInFrame for every box, the crops batched through the net; result[i] is for boxes[i].
absl::StatusOr<std::vector<std::vector<cv::Point2f>>> LandmarksInFrameBatch(
    FaceLandmark68Net& net, const cv::Mat& image, const std::vector<cv::Rect2f>& boxes);

// Centres of the left eye (points 36-41), right eye (42-47) and mouth (48-67).
struct FaceRefPoints {
  cv::Point2f left_eye, right_eye, mouth;
};
FaceRefPoints RefPoints(const std::vector<cv::Point2f>& landmarks68);

// `landmark_crop`: the size of the crop the landmarks were computed on (ClipBoxToImage of the
// detection box); the package caps the box's width at landmark_crop.width + x (and the height
// likewise). An empty size skips the cap.
cv::Rect2f DlibAlignBox(const std::vector<cv::Point2f>& landmarks68,
                        cv::Size landmark_crop = cv::Size());
cv::Rect2f MinBboxAlignBox(const std::vector<cv::Point2f>& landmarks68, float padding = 0.2f);

// The 2x3 similarity matrix (frame -> aligned crop of `size` pixels).
cv::Mat AlignmentTransform(const std::vector<cv::Point2f>& landmarks68, int size);
cv::Mat AlignFace(const cv::Mat& image, const std::vector<cv::Point2f>& landmarks68, int size,
                  bool replicate_border = false);

// The clipped crop of `box` (a view into `image`); empty Mat when the box is outside.
cv::Mat CropBox(const cv::Mat& image, const cv::Rect2f& box);

}  // namespace rubi::faces

#endif  // RUBI_MODELS_FACES_FACE_GEOMETRY_H_
