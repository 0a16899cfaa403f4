// MakeFaceDetector and the four detector back-ends (pipeline.h).
#include <algorithm>
#include <opencv2/imgproc.hpp>
#include <opencv2/objdetect.hpp>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "models/faces/faceapi_nets.h"
#include "models/faces/pipeline.h"

namespace rubi::faces {
namespace {

namespace fs = std::filesystem;

constexpr char kDefaultHaar[] = "/usr/share/opencv4/haarcascades/haarcascade_frontalface_alt2.xml";
constexpr char kFetchHint[] = "run scripts/fetch-face-models.sh";

// Drops small boxes and sorts best first (ties: larger first, so the order is deterministic).
std::vector<DetectedFace> Finish(std::vector<DetectedFace> faces, int min_pixels) {
  faces.erase(std::remove_if(faces.begin(), faces.end(),
                             [&](const DetectedFace& f) {
                               return std::min(f.box.width, f.box.height) < min_pixels;
                             }),
              faces.end());
  std::stable_sort(faces.begin(), faces.end(), [](const DetectedFace& a, const DetectedFace& b) {
    if (a.score != b.score) return a.score > b.score;
    return a.box.area() > b.box.area();
  });
  return faces;
}

absl::Status CheckImage(const cv::Mat& image) {
  if (image.empty()) return absl::InvalidArgumentError("the image is empty");
  if (image.depth() != CV_8U ||
      (image.channels() != 1 && image.channels() != 3 && image.channels() != 4)) {
    return absl::InvalidArgumentError(
        absl::StrCat("the image must be 8-bit grey, BGR or BGRA; got OpenCV type ", image.type()));
  }
  return absl::OkStatus();
}

cv::Mat ToGrey(const cv::Mat& image) {
  if (image.channels() == 1) return image;
  cv::Mat grey;
  cv::cvtColor(image, grey, image.channels() == 3 ? cv::COLOR_BGR2GRAY : cv::COLOR_BGRA2GRAY);
  return grey;
}

cv::Mat ToBgr(const cv::Mat& image) {
  if (image.channels() == 3) return image;
  cv::Mat bgr;
  cv::cvtColor(image, bgr, image.channels() == 1 ? cv::COLOR_GRAY2BGR : cv::COLOR_BGRA2BGR);
  return bgr;
}

class HaarDetector : public FaceDetector {
 public:
  HaarDetector(cv::CascadeClassifier cascade, int min_pixels)
      : cascade_(std::move(cascade)), min_pixels_(min_pixels) {}
  DetectorKind kind() const override { return DetectorKind::kHaar; }
  absl::StatusOr<std::vector<DetectedFace>> Detect(const cv::Mat& image) override {
    if (absl::Status s = CheckImage(image); !s.ok()) return s;
    cv::Mat grey;
    cv::equalizeHist(ToGrey(image), grey);
    std::vector<cv::Rect> boxes;
    try {
      cascade_.detectMultiScale(grey, boxes, 1.1, 3, 0, cv::Size(min_pixels_, min_pixels_));
    } catch (const cv::Exception& e) {
      return absl::InternalError(absl::StrCat("Haar cascade: ", e.what()));
    }
    std::vector<DetectedFace> faces;
    for (const cv::Rect& b : boxes) faces.push_back({cv::Rect2f(b), 1.0f});
    return Finish(std::move(faces), min_pixels_);
  }

 private:
  cv::CascadeClassifier cascade_;
  int min_pixels_;
};

template <typename Net>
class FaceApiDetector : public FaceDetector {
 public:
  FaceApiDetector(DetectorKind kind, std::unique_ptr<Net> net, int min_pixels)
      : kind_(kind), net_(std::move(net)), min_pixels_(min_pixels) {}
  DetectorKind kind() const override { return kind_; }
  absl::StatusOr<std::vector<DetectedFace>> Detect(const cv::Mat& image) override {
    if (absl::Status s = CheckImage(image); !s.ok()) return s;
    auto dets = net_->DetectBgr(image);
    if (!dets.ok()) return dets.status();
    std::vector<DetectedFace> faces;
    for (const FaceDetection& d : *dets) faces.push_back({d.box, d.score});
    return Finish(std::move(faces), min_pixels_);
  }

 private:
  DetectorKind kind_;
  std::unique_ptr<Net> net_;
  int min_pixels_;
};

class YuNetDetector : public FaceDetector {
 public:
  YuNetDetector(cv::Ptr<cv::FaceDetectorYN> net, int min_pixels)
      : net_(std::move(net)), min_pixels_(min_pixels) {}
  DetectorKind kind() const override { return DetectorKind::kYuNet; }
  absl::StatusOr<std::vector<DetectedFace>> Detect(const cv::Mat& image) override {
    if (absl::Status s = CheckImage(image); !s.ok()) return s;
    cv::Mat out;
    try {
      net_->setInputSize(image.size());
      net_->detect(ToBgr(image), out);
    } catch (const cv::Exception& e) {
      return absl::InternalError(absl::StrCat("YuNet: ", e.what()));
    }
    std::vector<DetectedFace> faces;
    for (int i = 0; i < out.rows; ++i) {
      const float* r = out.ptr<float>(i);  // x, y, w, h, 5 landmarks (x, y), score
      faces.push_back({cv::Rect2f(r[0], r[1], r[2], r[3]), r[14]});
    }
    return Finish(std::move(faces), min_pixels_);
  }

 private:
  cv::Ptr<cv::FaceDetectorYN> net_;
  int min_pixels_;
};

bool HasFaceApi(const fs::path& dir, const char* manifest) {
  std::error_code ec;
  return !dir.empty() && fs::exists(dir / manifest, ec);
}

}  // namespace

const char* DetectorName(DetectorKind kind) {
  switch (kind) {
    case DetectorKind::kHaar:
      return "haar";
    case DetectorKind::kTinyFaceDetector:
      return "tiny";
    case DetectorKind::kSsdMobilenetV1:
      return "ssd";
    case DetectorKind::kYuNet:
      return "yunet";
  }
  return "?";
}

absl::StatusOr<DetectorKind> ParseDetectorName(std::string_view name) {
  for (DetectorKind k : {DetectorKind::kHaar, DetectorKind::kTinyFaceDetector,
                         DetectorKind::kSsdMobilenetV1, DetectorKind::kYuNet}) {
    if (name == DetectorName(k)) return k;
  }
  return absl::InvalidArgumentError(absl::StrCat("unknown face detector '", std::string(name),
                                                 "'; expected haar, tiny, ssd or yunet"));
}

DetectorKind BestAvailableDetector(const DetectorConfig& config) {
  // Tiny before SSD: on Yale it finds as many faces (docs/faces-results.md) at ~1/10 the cost,
  // which is what keeps a frame within the 50 ms budget.
  if (HasFaceApi(config.faceapi_dir, "tiny_face_detector_model-weights_manifest.json")) {
    return DetectorKind::kTinyFaceDetector;
  }
  if (HasFaceApi(config.faceapi_dir, "ssd_mobilenetv1_model-weights_manifest.json")) {
    return DetectorKind::kSsdMobilenetV1;
  }
  std::error_code ec;
  if (!config.yunet_model.empty() && fs::exists(config.yunet_model, ec))
    return DetectorKind::kYuNet;
  return DetectorKind::kHaar;
}

absl::StatusOr<std::unique_ptr<FaceDetector>> MakeFaceDetector(const DetectorConfig& config) {
  if (config.min_face_pixels < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("min_face_pixels must be >= 1; got ", config.min_face_pixels));
  }
  if (!(config.score_threshold > 0.0f && config.score_threshold < 1.0f)) {
    return absl::InvalidArgumentError(
        absl::StrCat("score_threshold must be in (0, 1); got ", config.score_threshold));
  }
  std::error_code ec;
  switch (config.kind) {
    case DetectorKind::kHaar: {
      const fs::path path =
          config.haar_cascade.empty() ? fs::path(kDefaultHaar) : config.haar_cascade;
      if (!fs::exists(path, ec)) {
        return absl::NotFoundError(absl::StrCat("Haar cascade ", path.string(),
                                                " not found (Debian package opencv-data)"));
      }
      cv::CascadeClassifier cascade;
      if (!cascade.load(path.string())) {
        return absl::InvalidArgumentError(
            absl::StrCat(path.string(), " is not a cascade OpenCV can load"));
      }
      return std::unique_ptr<FaceDetector>(
          std::make_unique<HaarDetector>(std::move(cascade), config.min_face_pixels));
    }
    case DetectorKind::kTinyFaceDetector: {
      if (config.tiny_input_size < 128 || config.tiny_input_size > 608 ||
          config.tiny_input_size % 32 != 0) {
        return absl::InvalidArgumentError(
            absl::StrCat("tiny_input_size must be a multiple of 32 in [128, 608]; got ",
                         config.tiny_input_size));
      }
      if (config.faceapi_dir.empty()) {
        return absl::NotFoundError(
            absl::StrCat("no face-api weights directory configured; ", kFetchHint));
      }
      TinyFaceDetector::Options o;
      o.input_size = config.tiny_input_size;
      o.score_threshold = config.score_threshold;
      o.backend = config.net_backend;
      auto net = TinyFaceDetector::Create(config.faceapi_dir, o);
      if (!net.ok()) {
        return absl::Status(net.status().code(),
                            absl::StrCat(net.status().message(), " (", kFetchHint, ")"));
      }
      return std::unique_ptr<FaceDetector>(std::make_unique<FaceApiDetector<TinyFaceDetector>>(
          DetectorKind::kTinyFaceDetector, std::move(*net), config.min_face_pixels));
    }
    case DetectorKind::kSsdMobilenetV1: {
      if (config.faceapi_dir.empty()) {
        return absl::NotFoundError(
            absl::StrCat("no face-api weights directory configured; ", kFetchHint));
      }
      SsdMobilenetV1::Options o;
      o.min_confidence = config.score_threshold;
      o.backend = config.net_backend;
      auto net = SsdMobilenetV1::Create(config.faceapi_dir, o);
      if (!net.ok()) {
        return absl::Status(net.status().code(),
                            absl::StrCat(net.status().message(), " (", kFetchHint, ")"));
      }
      return std::unique_ptr<FaceDetector>(std::make_unique<FaceApiDetector<SsdMobilenetV1>>(
          DetectorKind::kSsdMobilenetV1, std::move(*net), config.min_face_pixels));
    }
    case DetectorKind::kYuNet: {
      if (config.yunet_model.empty()) {
        return absl::NotFoundError(
            "the YuNet detector needs a model file (yunet_model); none is "
            "configured");
      }
      if (!fs::exists(config.yunet_model, ec)) {
        return absl::NotFoundError(
            absl::StrCat("YuNet model ", config.yunet_model.string(), " not found"));
      }
      cv::Ptr<cv::FaceDetectorYN> net;
      try {
        net = cv::FaceDetectorYN::create(config.yunet_model.string(), "", cv::Size(320, 320),
                                         config.score_threshold, 0.3f, 5000);
      } catch (const cv::Exception& e) {
        return absl::InvalidArgumentError(absl::StrCat("YuNet model ", config.yunet_model.string(),
                                                       " cannot be loaded: ", e.what()));
      }
      if (net.empty()) {
        return absl::InvalidArgumentError(
            absl::StrCat("YuNet model ", config.yunet_model.string(), " cannot be loaded"));
      }
      return std::unique_ptr<FaceDetector>(
          std::make_unique<YuNetDetector>(std::move(net), config.min_face_pixels));
    }
  }
  return absl::InvalidArgumentError("unknown detector kind");
}

}  // namespace rubi::faces
