// Image preprocessing exactly as @vladmandic/face-api 1.7.15 does it for tensor inputs
// (NetInput.toBatchTensor): pad to a square with zeros (black), then tf.image.resizeBilinear with
// alignCorners=false and halfPixelCenters=false (source = destination * in/out, no half-pixel
// offset - not what cv::resize does, hence our own resize).
//
// Everything here produces or consumes CV_32FC3 images in RGB order with values in [0, 255]
// (HWC, i.e. the package's batch tensor for one image).
#ifndef RUBI_MODELS_FACES_PREPROCESS_H_
#define RUBI_MODELS_FACES_PREPROCESS_H_

#include <array>
#include <opencv2/core.hpp>

#include "absl/status/statusor.h"

namespace rubi::faces {

// 8-bit BGR (CV_8UC3), grey (CV_8UC1) or BGRA (CV_8UC4) -> CV_32FC3 RGB in [0, 255].
// InvalidArgument for an empty image or another type.
absl::StatusOr<cv::Mat> ToRgbFloat(const cv::Mat& image);

// Zero-pads the shorter side. center=false pads only at the bottom/right (detectors);
// center=true puts round(diff/2) after and the rest before (feature nets, recognition).
cv::Mat PadToSquare(const cv::Mat& rgb, bool center);

// tf.image.resizeBilinear(alignCorners=false, halfPixelCenters=false) to size x size.
cv::Mat ResizeBilinearTf(const cv::Mat& rgb, int size);

// ToRgbFloat + PadToSquare + ResizeBilinearTf (resize skipped when already size x size).
absl::StatusOr<cv::Mat> PrepareSquareInput(const cv::Mat& image, int size, bool center);

// HWC RGB float -> NCHW blob [1, 3, H, W] with value (x - mean[c]) / divisor, computed in float
// in that order (as the package does).
cv::Mat ToNchwBlob(const cv::Mat& rgb, const std::array<float, 3>& mean, float divisor);

}  // namespace rubi::faces

#endif  // RUBI_MODELS_FACES_PREPROCESS_H_
