// Native C++ implementations, on XNNPACK or OpenCV 4.6's dnn module (net_backend.h), of the
// pretrained networks of the npm package @vladmandic/face-api 1.7.15, built from the package's
// TensorFlow.js weight manifests (fetched by scripts/fetch-face-models.sh into <model_dir> =
// ${RUBI_MODELS}/face-api). The package's TypeScript sources served as the specification; outputs
// agree with the JS library run in Node (see tests/unit/faceapi_agreement_test.cc for the measured
// tolerances).
//
// Inputs. Every Run/Detect method takes the *preprocessed* image: a square cv::Mat of type
// CV_32FC3, RGB channel order, values in [0, 255], HWC (interleaved) - exactly the package's
// batch tensor for one image (NetInput.toBatchTensor). Each net then applies its own
// normalisation internally (stated per class). The *Bgr* conveniences take an ordinary 8-bit
// OpenCV image (BGR, grey or BGRA) and do the package's preprocessing first (preprocess.h):
// zero-pad to a square (centred for the face nets, bottom/right for the detectors) and resize
// with tf.image.resizeBilinear semantics.
//
// Backends. Every Create takes a NetBackend (default kXnnpack, the faster; see net_backend.h).
//
// Threads. Each instance owns one compiled network and serialises calls with a mutex; use one
// instance per worker thread for parallelism. A kXnnpack forward pass runs on the calling thread;
// a kOpenCv one uses OpenCV's global setting (cv::setNumThreads), which this library never
// changes: call cv::setNumThreads(1) in the process for one thread per invocation.
//
// Errors: Create fails with NotFound (missing manifest/shard), DataLoss (shard size mismatch) or
// InvalidArgument (a tensor's shape is not what the architecture needs), naming file and tensor.
// Run/Detect fail with InvalidArgument for a wrong input size/type and Internal if the backend
// fails.
#ifndef RUBI_MODELS_FACES_FACEAPI_NETS_H_
#define RUBI_MODELS_FACES_FACEAPI_NETS_H_

#include <array>
#include <filesystem>
#include <memory>
#include <mutex>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "models/faces/net_backend.h"

namespace rubi::faces {

// Mean RGB the face nets (expression, landmarks, recognition) subtract before dividing by 255.
inline constexpr std::array<float, 3> kFaceMeanRgb = {122.782f, 117.001f, 104.298f};

// 7-way facial expression classifier. Input 112x112 (see top); normalised (x - kFaceMeanRgb)/255.
// Output: softmax probabilities in kLabels order.
class FaceExpressionNet {
 public:
  static constexpr int kInputSize = 112;
  static constexpr std::array<const char*, 7> kLabels = {
      "neutral", "happy", "sad", "angry", "fearful", "disgusted", "surprised"};
  using Probabilities = std::array<float, 7>;

  // Reads <model_dir>/face_expression_model-weights_manifest.json.
  static absl::StatusOr<std::unique_ptr<FaceExpressionNet>> Create(
      const std::filesystem::path& model_dir, NetBackend backend = NetBackend::kXnnpack);
  absl::StatusOr<Probabilities> Run(const cv::Mat& rgb112);
  absl::StatusOr<Probabilities> RunBgr(const cv::Mat& face_crop);
  // RunBgr on every crop, the crops batched through the net (net_backend.h, RunBatch).
  absl::StatusOr<std::vector<Probabilities>> RunBgrBatch(const std::vector<cv::Mat>& face_crops);

 private:
  FaceExpressionNet() = default;
  std::unique_ptr<internal::CompiledNet> net_;
  std::mutex mu_;
};

// 68-point landmarks (iBUG 300-W order). Input 112x112, normalised like the expression net.
// `tiny` selects face_landmark_68_tiny_model (3 dense blocks) instead of the full model.
class FaceLandmark68Net {
 public:
  static constexpr int kInputSize = 112;
  using Points = std::array<cv::Point2f, 68>;

  static absl::StatusOr<std::unique_ptr<FaceLandmark68Net>> Create(
      const std::filesystem::path& model_dir, bool tiny = false,
      NetBackend backend = NetBackend::kXnnpack);
  // Raw output: 68 points relative to the square input, x and y in [0, 1] (typically).
  absl::StatusOr<Points> Run(const cv::Mat& rgb112);
  // Points in pixels of `face_crop` (the package's postProcess: undo the centred padding).
  absl::StatusOr<Points> RunBgr(const cv::Mat& face_crop);
  // RunBgr on every crop, the crops batched through the net (net_backend.h, RunBatch).
  absl::StatusOr<std::vector<Points>> RunBgrBatch(const std::vector<cv::Mat>& face_crops);

 private:
  FaceLandmark68Net() = default;
  std::unique_ptr<internal::CompiledNet> net_;
  std::mutex mu_;
};

// 128-d face descriptor (ResNet-34-like, port of dlib's model; same person ~ Euclidean distance
// < 0.6). Input 150x150, normalised (x - kFaceMeanRgb)/255. Output is not L2-normalised.
class FaceRecognitionNet {
 public:
  static constexpr int kInputSize = 150;
  using Descriptor = std::array<float, 128>;

  static absl::StatusOr<std::unique_ptr<FaceRecognitionNet>> Create(
      const std::filesystem::path& model_dir, NetBackend backend = NetBackend::kXnnpack);
  absl::StatusOr<Descriptor> Run(const cv::Mat& rgb150);
  absl::StatusOr<Descriptor> RunBgr(const cv::Mat& face_crop);
  // RunBgr on every crop, the crops batched through the net (net_backend.h, RunBatch).
  absl::StatusOr<std::vector<Descriptor>> RunBgrBatch(const std::vector<cv::Mat>& face_crops);

 private:
  FaceRecognitionNet() = default;
  std::unique_ptr<internal::CompiledNet> net_;
  std::mutex mu_;
};

// A detected face. `box` is in the units the returning method states.
struct FaceDetection {
  float score = 0.0f;
  cv::Rect2f box;
};

// Tiny-YOLOv2-style face detector with depthwise-separable convs. Input inputSize x inputSize,
// normalised (x - {117.001, 114.697, 97.404}) / 255. Output grid [1, 25, S, S] (S = size/32;
// channel = anchor * 5 + {x, y, w, h, objectness}), decoded with the package's 5 anchors,
// sigmoid objectness > score_threshold, then NMS at IoU 0.4.
class TinyFaceDetector {
 public:
  struct Options {
    int input_size = 416;          // multiple of 32 in [128, 608]
    float score_threshold = 0.5f;  // package default
    float iou_threshold = 0.4f;    // package constant
    NetBackend backend = NetBackend::kXnnpack;
  };
  static constexpr std::array<float, 10> kAnchors = {1.603231f, 2.094468f, 6.041143f, 7.080126f,
                                                     2.882459f, 3.518061f, 4.266906f, 5.178857f,
                                                     9.041765f, 10.66308f};

  static absl::StatusOr<std::unique_ptr<TinyFaceDetector>> Create(
      const std::filesystem::path& model_dir, const Options& options);
  static absl::StatusOr<std::unique_ptr<TinyFaceDetector>> Create(
      const std::filesystem::path& model_dir) {
    return Create(model_dir, Options{});
  }
  const Options& options() const { return options_; }

  // The raw network output [1, 25, S, S] for a preprocessed input of options().input_size.
  absl::StatusOr<cv::Mat> Forward(const cv::Mat& rgb);
  // Detections on a preprocessed square input; boxes relative to it ([0, 1]).
  absl::StatusOr<std::vector<FaceDetection>> Detect(const cv::Mat& rgb);
  // Detections on an 8-bit image; boxes in its pixels (bottom/right padding undone as the
  // package does).
  absl::StatusOr<std::vector<FaceDetection>> DetectBgr(const cv::Mat& image);

 private:
  TinyFaceDetector() = default;
  std::vector<FaceDetection> Decode(const cv::Mat& grid, float correction_x,
                                    float correction_y) const;
  Options options_;
  std::unique_ptr<internal::CompiledNet> net_;
  std::mutex mu_;
};

// SSD-MobileNetV1 face detector. Input 512x512, normalised x / 127.5 - 1. Outputs 5118 anchors'
// boxes [ymin, xmin, ymax, xmax] relative to the input and sigmoid scores; detections are the
// package's NMS (IoU 0.5, score > min_confidence, at most max_results).
class SsdMobilenetV1 {
 public:
  static constexpr int kInputSize = 512;
  static constexpr int kNumAnchors = 5118;
  struct Options {
    float min_confidence = 0.5f;  // package default
    int max_results = 100;        // package default
    float iou_threshold = 0.5f;   // package constant
    NetBackend backend = NetBackend::kXnnpack;
  };
  struct RawOutput {
    std::vector<std::array<float, 4>> boxes;  // kNumAnchors x [ymin, xmin, ymax, xmax]
    std::vector<float> scores;                // kNumAnchors
  };

  static absl::StatusOr<std::unique_ptr<SsdMobilenetV1>> Create(
      const std::filesystem::path& model_dir, const Options& options);
  static absl::StatusOr<std::unique_ptr<SsdMobilenetV1>> Create(
      const std::filesystem::path& model_dir) {
    return Create(model_dir, Options{});
  }
  const Options& options() const { return options_; }

  absl::StatusOr<RawOutput> Forward(const cv::Mat& rgb512);
  // Boxes relative to the square input, clipped to [0, 1].
  absl::StatusOr<std::vector<FaceDetection>> Detect(const cv::Mat& rgb512);
  // Boxes in pixels of `image`.
  absl::StatusOr<std::vector<FaceDetection>> DetectBgr(const cv::Mat& image);

 private:
  SsdMobilenetV1() = default;
  std::vector<FaceDetection> Select(const RawOutput& raw, float scale_x, float scale_y) const;
  Options options_;
  std::unique_ptr<internal::CompiledNet> net_;  // outputs: 6 x (box encoding, class prediction)
  std::vector<float> anchors_;                  // Output/extra_dim, kNumAnchors x 4
  std::mutex mu_;
};

}  // namespace rubi::faces

#endif  // RUBI_MODELS_FACES_FACEAPI_NETS_H_
