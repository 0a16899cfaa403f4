// Face pipeline: frame -> detect -> 68 landmarks -> align -> identity
// feature + expression channels. No gRPC and no storage here: the server owns
// enrolment records and hands the pipeline an immutable IdentityClassifier
// snapshot per classroom.
//
// Data flow for one face (architecture.md, flow 1):
//   FaceDetector::Detect (Haar | face-api Tiny | face-api SSD | YuNet)
//   -> FaceLandmark68Net on the box crop -> AlignFace (eyes level, fixed
//   scale) -> FaceEmbedder::Embed (classic LBP pyramid, or the 128-d face-api
//   descriptor) -> IdentityClassifier::Classify (enrolled person or unknown)
//   and FaceExpressionNet -> Expressions.
//
// Thread-safety: FacePipeline::Analyze may be called from several threads;
// each call borrows one of `workers` net sets (one per concurrent call), so
// calls beyond that wait. IdentityClassifier is immutable and shareable.
#ifndef RUBI_MODELS_FACES_PIPELINE_H_
#define RUBI_MODELS_FACES_PIPELINE_H_

#include <array>
#include <filesystem>
#include <functional>
#include <limits>
#include <memory>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"
#include "models/faces/age_gender_net.h"
#include "models/faces/net_backend.h"

namespace rubi::faces {

// ---- detection ---------------------------------------------------------------

enum class DetectorKind { kHaar, kTinyFaceDetector, kSsdMobilenetV1, kYuNet };
const char* DetectorName(DetectorKind kind);  // "haar", "tiny", "ssd", "yunet"
absl::StatusOr<DetectorKind> ParseDetectorName(std::string_view name);

struct DetectorConfig {
  DetectorKind kind = DetectorKind::kTinyFaceDetector;
  // face-api weights (scripts/fetch-face-models.sh), for kTiny / kSsd and the
  // landmark, recognition and expression nets.
  std::filesystem::path faceapi_dir;
  // Inference library for all face-api nets (net_backend.h).
  NetBackend net_backend = NetBackend::kXnnpack;
  // Haar cascade XML (default: opencv-data's haarcascade_frontalface_alt2).
  std::filesystem::path haar_cascade;
  // YuNet ONNX file (face_detection_yunet_2022mar.onnx works with OpenCV 4.6).
  std::filesystem::path yunet_model;
  float score_threshold = 0.5f;
  int tiny_input_size = 320;  // 416 misses 18 of 164 Yale faces; 320 is 2x faster (faces.md)
  int min_face_pixels = 24;   // smaller boxes are dropped
};

struct DetectedFace {
  cv::Rect2f box;  // pixels of the input frame
  float score = 0.0f;
};

class FaceDetector {
 public:
  virtual ~FaceDetector() = default;
  virtual DetectorKind kind() const = 0;
  // Boxes in `bgr`'s pixels, best first.
  virtual absl::StatusOr<std::vector<DetectedFace>> Detect(const cv::Mat& bgr) = 0;
};

// NotFound naming the missing file (and the command that fetches it).
absl::StatusOr<std::unique_ptr<FaceDetector>> MakeFaceDetector(const DetectorConfig& config);

// The best detector this machine has: SSD or Tiny when the face-api weights
// are present, else YuNet when configured, else Haar.
DetectorKind BestAvailableDetector(const DetectorConfig& config);

// ---- identity ----------------------------------------------------------------

enum class IdentityPipeline {
  kClassic,  // Gaussian pyramid (x1.2) + LBP histograms on overlapping patches
             // -> PCA -> multinomial logistic regression (dissertation ch. 2-3)
  kDeep,     // face-api 128-d descriptor -> per-classroom classifier
  kFused,    // both: feature = the 128-d descriptor followed by the classic feature; the
             // classifier fuses the two normalised distances (identity.h)
};
const char* IdentityPipelineName(IdentityPipeline p);  // "classic" / "deep" / "fused"
absl::StatusOr<IdentityPipeline> ParseIdentityPipeline(std::string_view name);

// A feature vector of one enrolled face image, labelled with its person.
struct LabelledFeature {
  std::string person_id;
  std::vector<float> feature;
};

struct IdentityResult {
  bool known = false;
  std::string person_id;    // empty when unknown
  float confidence = 0.0f;  // [0, 1]
  float distance = 0.0f;    // pipeline-specific; compared with threshold
  float threshold = 0.0f;
};

// Trained from the enrolled features of one classroom. Open-set: a face
// whose distance (deep: to the nearest person's mean descriptor; classic:
// 1 - top posterior) exceeds the threshold calibrated on the enrolment data
// is "unknown" (the calibration is documented in docs/faces.md).
class IdentityClassifier {
 public:
  virtual ~IdentityClassifier() = default;
  virtual IdentityPipeline pipeline() const = 0;
  virtual IdentityResult Classify(const std::vector<float>& feature) const = 0;
  virtual float threshold() const = 0;
  virtual int num_people() const = 0;
};

// How the open-set threshold is calibrated on the enrolment data (identity.h,
// CalibrateOpenSetThreshold): g = the keep_genuine quantile of the held-out genuine distances,
// i = the impostor_quantile quantile of the held-out impostor distances (each enrolment feature
// to the nearest *other* person, a stand-in for strangers); threshold = g + toward_impostors *
// (i - g) when i > g, else g. Each pipeline's default (DefaultCalibration, identity.h) was
// chosen on a tuning split of ORL and Yale subjects disjoint from the reported one
// (docs/faces-results.md, "Open set").
struct OpenSetCalibration {
  double keep_genuine = 0.95;
  double impostor_quantile = 0.05;
  double toward_impostors = 0.0;
};

struct IdentityTrainOptions {
  // Override the calibrated threshold (NaN keeps the calibration).
  float threshold_override = std::numeric_limits<float>::quiet_NaN();
  // nullopt: the pipeline's default (DefaultCalibration in identity.h).
  std::optional<OpenSetCalibration> calibration;
  uint64_t seed = 1;
};

// InvalidArgument when there is nothing to train on or features disagree in
// length. One person is allowed (then only the open-set test decides).
absl::StatusOr<std::shared_ptr<const IdentityClassifier>> TrainIdentityClassifier(
    IdentityPipeline pipeline, const std::vector<LabelledFeature>& enrolled,
    const IdentityTrainOptions& options = {});

// ---- the pipeline ------------------------------------------------------------

// The seven channels reported per face, in [0, 1], summing to 1.
struct Expressions {
  float anger = 0, disgust = 0, fear = 0, joy = 0, sadness = 0, surprise = 0, neutral = 0;
};

// The face-api expression net's softmax (order neutral, happy, sad, angry, fearful, disgusted,
// surprised) as channels: happy->joy, sad->sadness, angry->anger, fearful->fear,
// disgusted->disgust, surprised->surprise, neutral->neutral.
Expressions ExpressionsFromFaceApi(const std::array<float, 7>& probabilities);

struct StageTimes {
  double detect_ms = 0, landmarks_ms = 0, identity_ms = 0, expression_ms = 0;
  double age_gender_ms = 0;  // face-api's age/gender net (PipelineConfig::age_gender)
};

struct AnalyzedFace {
  DetectedFace detection;
  std::vector<cv::Point2f> landmarks;      // 68 points in frame pixels (empty if not run)
  std::vector<float> feature;              // identity feature of the configured pipeline
  std::optional<IdentityResult> identity;  // set when a classifier was given
  Expressions expressions;
  // face-api's age/gender estimate (age_gender_net.h) on the expression net's crop; unset when
  // PipelineConfig::age_gender skipped this face.
  std::optional<AgeGender> age_gender;
};

struct FrameResult {
  std::vector<AnalyzedFace> faces;
  StageTimes times;
};

// What the deep pipeline feeds the recognition net (docs/faces.md compares the two on ORL).
enum class DeepFaceCrop {
  kPackageBox,  // face-api's own: axis-aligned dlib box from the landmarks, cropped
  kSimilarity,  // AlignFace: rotated so the eyes are level, same scale and centre
};

// Which faces get face-api's age/gender net (one more 112x112 net per face, measured costlier than
// the landmark net; docs/faces.md, "Age and gender"). kUnknownOnly skips the faces the classifier
// names (with no classifier every face is unknown). Enrolment never runs it.
enum class AgeGenderMode { kOff, kUnknownOnly, kAll };
const char* AgeGenderModeName(AgeGenderMode m);  // "off" / "unknown" / "all"
absl::StatusOr<AgeGenderMode> ParseAgeGenderMode(std::string_view name);

struct PipelineConfig {
  DetectorConfig detector;
  IdentityPipeline identity = IdentityPipeline::kDeep;
  DeepFaceCrop deep_crop = DeepFaceCrop::kPackageBox;
  bool expressions = true;
  AgeGenderMode age_gender = AgeGenderMode::kAll;
  int max_faces = 16;  // per frame, largest first
  int workers = 2;     // concurrent Analyze calls (one net set each)
  // A frame's face crops through each per-face net (landmarks, descriptor, expressions) as one
  // batch (net_backend.h RunBatch) instead of one crop at a time. Off: batching gains nothing
  // measurable with XNNPACK (0.97-1.00x per frame, rubi-faces-scaling, docs/benchmarks.md) and
  // builds a runtime per batch size. Same results either way (up to float summation order).
  bool batch_faces = false;
};

// Per-frame hook between the landmark and the identity stages (models/faces/tracker.h decides
// it): called once per frame with every face's detection and landmarks filled in (feature and
// identity empty); returns, per face in that order, true when the face's identity feature (the
// descriptor net or the classic embedding) may be skipped. A skipped face keeps an empty `feature`
// and no `identity`; its expressions still run. A result of another length is an INTERNAL error.
using SkipIdentityFn = std::function<std::vector<bool>(const std::vector<AnalyzedFace>& faces)>;

struct AnalyzeOptions {
  SkipIdentityFn skip_identity;  // empty: every face gets its feature
};

class FacePipeline {
 public:
  static absl::StatusOr<std::unique_ptr<FacePipeline>> Create(const PipelineConfig& config);
  virtual ~FacePipeline() = default;

  // Analyses one decoded frame (BGR or grey, 8-bit). `classifier` may be null
  // (no identity decision, features still computed).
  virtual absl::StatusOr<FrameResult> Analyze(const cv::Mat& bgr,
                                              const IdentityClassifier* classifier,
                                              const AnalyzeOptions& options) = 0;
  absl::StatusOr<FrameResult> Analyze(const cv::Mat& bgr, const IdentityClassifier* classifier) {
    return Analyze(bgr, classifier, AnalyzeOptions{});
  }

  // The identity feature of an enrolment image. With is_face_crop the whole
  // image is the face box (no detection). Otherwise the image must show
  // exactly one face: InvalidArgument "no face found" / "N faces found".
  virtual absl::StatusOr<std::vector<float>> EnrollmentFeature(const cv::Mat& bgr,
                                                               bool is_face_crop) = 0;

  virtual const PipelineConfig& config() const = 0;
};

}  // namespace rubi::faces

#endif  // RUBI_MODELS_FACES_PIPELINE_H_
