// FacePipeline (pipeline.h): a pool of net sets, one borrowed per call.
#include "models/faces/pipeline.h"

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <mutex>
#include <opencv2/imgproc.hpp>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "models/faces/classic_features.h"
#include "models/faces/face_geometry.h"
#include "models/faces/faceapi_nets.h"

namespace rubi::faces {
namespace {

// Padding of the landmark-extent box the second landmark pass runs on (enrolment crops).
constexpr float kCropRefinePadding = 0.4f;

double MsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

// One result per crop, in order: the crops through `net` as one batch (RunBgrBatch) or one at a
// time (RunBgr).
template <typename Net>
auto RunEach(Net& net, const std::vector<cv::Mat>& crops, bool batch)
    -> decltype(net.RunBgrBatch(crops)) {
  if (batch) return net.RunBgrBatch(crops);
  typename decltype(net.RunBgrBatch(crops))::value_type out;
  out.reserve(crops.size());
  for (const cv::Mat& crop : crops) {
    auto r = net.RunBgr(crop);
    if (!r.ok()) return r.status();
    out.push_back(*std::move(r));
  }
  return out;
}

// LandmarksInFrame for every box, batched or one at a time; result[i] is for boxes[i].
absl::StatusOr<std::vector<std::vector<cv::Point2f>>> LandmarksOfEach(
    FaceLandmark68Net& net, const cv::Mat& image, const std::vector<cv::Rect2f>& boxes,
    bool batch) {
  if (batch) return LandmarksInFrameBatch(net, image, boxes);
  std::vector<std::vector<cv::Point2f>> out;
  out.reserve(boxes.size());
  for (const cv::Rect2f& box : boxes) {
    auto lm = LandmarksInFrame(net, image, box);
    if (!lm.ok()) return lm.status();
    out.push_back(*std::move(lm));
  }
  return out;
}

struct Worker {
  std::unique_ptr<FaceDetector> detector;
  std::unique_ptr<FaceLandmark68Net> landmarks;
  std::unique_ptr<FaceRecognitionNet> recognition;  // deep only
  std::unique_ptr<FaceExpressionNet> expression;    // when expressions are on
  std::unique_ptr<AgeGenderNet> age_gender;         // unless age_gender is kOff
};

absl::Status CheckFrame(const cv::Mat& image) {
  if (image.empty() || image.cols == 0 || image.rows == 0) {
    return absl::InvalidArgumentError("the image is empty (0 pixels)");
  }
  if (image.depth() != CV_8U ||
      (image.channels() != 1 && image.channels() != 3 && image.channels() != 4)) {
    return absl::InvalidArgumentError(
        absl::StrCat("the image must be 8-bit grey, BGR or BGRA; got ", image.channels(),
                     " channel(s) of OpenCV depth ", image.depth()));
  }
  return absl::OkStatus();
}

class PipelineImpl : public FacePipeline {
 public:
  explicit PipelineImpl(PipelineConfig config) : config_(std::move(config)) {}

  absl::Status Init() {
    if (config_.workers < 1 || config_.workers > 64) {
      return absl::InvalidArgumentError(
          absl::StrCat("workers must be in [1, 64]; got ", config_.workers));
    }
    if (config_.max_faces < 1) {
      return absl::InvalidArgumentError(
          absl::StrCat("max_faces must be >= 1; got ", config_.max_faces));
    }
    for (int i = 0; i < config_.workers; ++i) {
      auto w = std::make_unique<Worker>();
      auto det = MakeFaceDetector(config_.detector);
      if (!det.ok()) return det.status();
      w->detector = std::move(*det);
      auto lm = FaceLandmark68Net::Create(config_.detector.faceapi_dir, false,
                                          config_.detector.net_backend);
      if (!lm.ok()) return lm.status();
      w->landmarks = std::move(*lm);
      if (config_.identity != IdentityPipeline::kClassic) {
        auto rec =
            FaceRecognitionNet::Create(config_.detector.faceapi_dir, config_.detector.net_backend);
        if (!rec.ok()) return rec.status();
        w->recognition = std::move(*rec);
      }
      if (config_.expressions) {
        auto ex =
            FaceExpressionNet::Create(config_.detector.faceapi_dir, config_.detector.net_backend);
        if (!ex.ok()) return ex.status();
        w->expression = std::move(*ex);
      }
      if (config_.age_gender != AgeGenderMode::kOff) {
        auto ag = AgeGenderNet::Create(config_.detector.faceapi_dir, config_.detector.net_backend);
        if (!ag.ok()) return ag.status();
        w->age_gender = std::move(*ag);
      }
      free_.push_back(w.get());
      workers_.push_back(std::move(w));
    }
    return absl::OkStatus();
  }

  const PipelineConfig& config() const override { return config_; }

  absl::StatusOr<FrameResult> Analyze(const cv::Mat& bgr, const IdentityClassifier* classifier,
                                      const AnalyzeOptions& options) override {
    if (absl::Status s = CheckFrame(bgr); !s.ok()) return s;
    if (classifier && classifier->pipeline() != config_.identity) {
      return absl::InvalidArgumentError(absl::StrCat(
          "the identity classifier is for the ", IdentityPipelineName(classifier->pipeline()),
          " pipeline but this pipeline computes ", IdentityPipelineName(config_.identity),
          " features"));
    }
    Lease lease(*this);
    Worker& w = *lease.worker;
    FrameResult result;
    auto t0 = std::chrono::steady_clock::now();
    auto dets = w.detector->Detect(bgr);
    if (!dets.ok()) return dets.status();
    result.times.detect_ms = MsSince(t0);
    // Largest first, then cap.
    std::stable_sort(dets->begin(), dets->end(), [](const DetectedFace& a, const DetectedFace& b) {
      return a.box.area() > b.box.area();
    });
    if (static_cast<int>(dets->size()) > config_.max_faces) dets->resize(config_.max_faces);
    if (absl::Status s = AnalyzeFaces(w, bgr, *dets, classifier, options, &result); !s.ok()) {
      return s;
    }
    return result;
  }

  absl::StatusOr<std::vector<float>> EnrollmentFeature(const cv::Mat& bgr,
                                                       bool is_face_crop) override {
    if (absl::Status s = CheckFrame(bgr); !s.ok()) return s;
    Lease lease(*this);
    Worker& w = *lease.worker;
    cv::Rect2f box(0, 0, static_cast<float>(bgr.cols), static_cast<float>(bgr.rows));
    if (is_face_crop) {
      // A crop is framed unlike a detector box (tighter or looser), and the landmark net was
      // trained on detector boxes: locate the face once, then run the landmarks again on a
      // detector-like box around the first estimate (ORL deep: 97.0% -> 98.5%, docs/faces.md).
      auto first = LandmarksInFrame(*w.landmarks, bgr, box);
      if (!first.ok()) return first.status();
      box = MinBboxAlignBox(*first, kCropRefinePadding);
    } else {
      auto dets = w.detector->Detect(bgr);
      if (!dets.ok()) return dets.status();
      if (dets->empty()) {
        return absl::InvalidArgumentError(absl::StrCat(
            "no face found in the image (", DetectorName(config_.detector.kind),
            " detector, faces smaller than ", config_.detector.min_face_pixels, " px ignored)"));
      }
      if (dets->size() > 1) {
        return absl::InvalidArgumentError(absl::StrCat(
            dets->size(), " faces found; an enrolment image must show exactly one face"));
      }
      box = (*dets)[0].box;
    }
    AnalyzedFace face;
    StageTimes times;
    if (absl::Status s = AnalyzeFace(w, bgr, box, nullptr, &face, &times, false); !s.ok()) {
      return s;
    }
    if (face.feature.empty()) {
      return absl::InvalidArgumentError("the face is too small or degenerate to describe");
    }
    return face.feature;
  }

 private:
  // Borrows a worker for the lifetime of the lease (waits while all are busy).
  struct Lease {
    explicit Lease(PipelineImpl& p) : pipeline(p) {
      std::unique_lock<std::mutex> lock(p.mu_);
      p.cv_.wait(lock, [&] { return !p.free_.empty(); });
      worker = p.free_.back();
      p.free_.pop_back();
    }
    ~Lease() {
      {
        std::lock_guard<std::mutex> lock(pipeline.mu_);
        pipeline.free_.push_back(worker);
      }
      pipeline.cv_.notify_one();
    }
    PipelineImpl& pipeline;
    Worker* worker = nullptr;
  };

  // A frame's faces stage by stage - landmarks of every face, the skip-identity hook, identity
  // features, expressions (and age/gender) - each stage's crops through its net one by one or,
  // with config_.batch_faces, as one batch (RunEach). Per face the arithmetic is AnalyzeFace's.
  absl::Status AnalyzeFaces(Worker& w, const cv::Mat& image, const std::vector<DetectedFace>& dets,
                            const IdentityClassifier* classifier, const AnalyzeOptions& options,
                            FrameResult* result) {
    std::vector<AnalyzedFace>& faces = result->faces;
    StageTimes& times = result->times;
    faces.resize(dets.size());
    if (faces.empty()) return absl::OkStatus();
    auto t0 = std::chrono::steady_clock::now();
    std::vector<cv::Rect2f> boxes;
    for (const DetectedFace& d : dets) boxes.push_back(d.box);
    auto lms = LandmarksOfEach(*w.landmarks, image, boxes, config_.batch_faces);
    if (!lms.ok()) return lms.status();
    for (size_t i = 0; i < faces.size(); ++i) {
      faces[i].detection = dets[i];
      faces[i].landmarks = std::move((*lms)[i]);
    }
    times.landmarks_ms += MsSince(t0);

    std::vector<bool> skip(faces.size(), false);
    if (options.skip_identity) {
      skip = options.skip_identity(faces);
      if (skip.size() != faces.size()) {
        return absl::InternalError(absl::StrCat("the skip-identity hook answered ", skip.size(),
                                                " decisions for ", faces.size(), " faces"));
      }
    }

    t0 = std::chrono::steady_clock::now();
    if (config_.identity != IdentityPipeline::kClassic &&
        config_.deep_crop == DeepFaceCrop::kPackageBox) {
      std::vector<cv::Mat> crops;
      std::vector<size_t> who;
      for (size_t i = 0; i < faces.size(); ++i) {
        if (skip[i]) continue;
        const cv::Size landmark_crop = ClipBoxToImage(boxes[i], image.size()).size();
        cv::Mat crop = CropBox(image, DlibAlignBox(faces[i].landmarks, landmark_crop));
        if (crop.empty()) continue;  // no feature, as in AnalyzeFace
        crops.push_back(crop);
        who.push_back(i);
      }
      if (!crops.empty()) {
        auto d = RunEach(*w.recognition, crops, config_.batch_faces);
        if (!d.ok()) return d.status();
        for (size_t k = 0; k < who.size(); ++k) {
          std::vector<float>& f = faces[who[k]].feature;
          f.assign((*d)[k].begin(), (*d)[k].end());
          if (config_.identity == IdentityPipeline::kFused) {  // as IdentityFeature: + classic
            const std::vector<float> classic =
                ClassicEmbed(AlignFace(image, faces[who[k]].landmarks, kClassicFaceSize, true));
            if (classic.empty()) {
              f.clear();
            } else {
              f.insert(f.end(), classic.begin(), classic.end());
            }
          }
        }
      }
    } else {
      for (size_t i = 0; i < faces.size(); ++i) {
        if (skip[i]) continue;
        auto feature = IdentityFeature(w, image, faces[i].landmarks);
        if (!feature.ok()) return feature.status();
        faces[i].feature = std::move(*feature);
      }
    }
    for (AnalyzedFace& face : faces) {
      if (classifier && !face.feature.empty()) face.identity = classifier->Classify(face.feature);
    }
    times.identity_ms += MsSince(t0);

    // The expression and age/gender nets share face-api's crop (the landmarks' bounding box).
    std::vector<cv::Mat> crops(faces.size());
    for (size_t i = 0; i < faces.size(); ++i) {
      crops[i] = CropBox(image, MinBboxAlignBox(faces[i].landmarks));
    }
    if (w.expression) {
      t0 = std::chrono::steady_clock::now();
      std::vector<cv::Mat> batch;
      std::vector<size_t> who;
      for (size_t i = 0; i < faces.size(); ++i) {
        if (crops[i].empty()) continue;
        batch.push_back(crops[i]);
        who.push_back(i);
      }
      if (!batch.empty()) {
        auto p = RunEach(*w.expression, batch, config_.batch_faces);
        if (!p.ok()) return p.status();
        for (size_t k = 0; k < who.size(); ++k) {
          faces[who[k]].expressions = ExpressionsFromFaceApi((*p)[k]);
        }
      }
      times.expression_ms += MsSince(t0);
    }
    if (w.age_gender) {
      t0 = std::chrono::steady_clock::now();
      for (size_t i = 0; i < faces.size(); ++i) {
        AnalyzedFace& face = faces[i];
        const bool age =
            config_.age_gender == AgeGenderMode::kAll || !face.identity || !face.identity->known;
        if (!age || crops[i].empty()) continue;
        auto ag = w.age_gender->RunBgr(crops[i]);
        if (!ag.ok()) return ag.status();
        face.age_gender = *ag;
      }
      times.age_gender_ms += MsSince(t0);
    }
    return absl::OkStatus();
  }

  absl::Status AnalyzeFace(Worker& w, const cv::Mat& image, const cv::Rect2f& box,
                           const IdentityClassifier* classifier, AnalyzedFace* face,
                           StageTimes* times, bool expressions = true, bool landmarks_done = false,
                           bool identity = true) {
    auto t0 = std::chrono::steady_clock::now();
    if (!landmarks_done) {
      auto lm = LandmarksInFrame(*w.landmarks, image, box);
      if (!lm.ok()) return lm.status();
      face->landmarks = std::move(*lm);
      times->landmarks_ms += MsSince(t0);
    }

    if (identity) {
      t0 = std::chrono::steady_clock::now();
      auto feature = IdentityFeature(w, image, face->landmarks);
      if (!feature.ok()) return feature.status();
      face->feature = std::move(*feature);
      if (classifier && !face->feature.empty()) {
        face->identity = classifier->Classify(face->feature);
      }
      times->identity_ms += MsSince(t0);
    }

    // The expression and age/gender nets share face-api's crop (the landmarks' bounding box).
    const bool age =
        expressions && w.age_gender &&
        (config_.age_gender == AgeGenderMode::kAll || !face->identity || !face->identity->known);
    cv::Mat crop;
    if ((expressions && w.expression) || age) {
      crop = CropBox(image, MinBboxAlignBox(face->landmarks));
    }
    if (expressions && w.expression) {
      t0 = std::chrono::steady_clock::now();
      if (!crop.empty()) {
        auto p = w.expression->RunBgr(crop);
        if (!p.ok()) return p.status();
        face->expressions = ExpressionsFromFaceApi(*p);
      }
      times->expression_ms += MsSince(t0);
    }
    if (age && !crop.empty()) {
      t0 = std::chrono::steady_clock::now();
      auto ag = w.age_gender->RunBgr(crop);
      if (!ag.ok()) return ag.status();
      face->age_gender = *ag;
      times->age_gender_ms += MsSince(t0);
    }
    return absl::OkStatus();
  }

  absl::StatusOr<std::vector<float>> IdentityFeature(Worker& w, const cv::Mat& image,
                                                     const std::vector<cv::Point2f>& lm) {
    if (config_.identity == IdentityPipeline::kClassic) {
      return ClassicEmbed(AlignFace(image, lm, kClassicFaceSize, true));
    }
    if (config_.identity == IdentityPipeline::kFused) {
      auto deep = DeepFeature(w, image, lm);
      if (!deep.ok() || deep->empty()) return deep;
      std::vector<float> classic = ClassicEmbed(AlignFace(image, lm, kClassicFaceSize, true));
      if (classic.empty()) return std::vector<float>();
      deep->insert(deep->end(), classic.begin(), classic.end());
      return deep;
    }
    return DeepFeature(w, image, lm);
  }

  absl::StatusOr<std::vector<float>> DeepFeature(Worker& w, const cv::Mat& image,
                                                 const std::vector<cv::Point2f>& lm) {
    const cv::Mat crop = config_.deep_crop == DeepFaceCrop::kPackageBox
                             ? CropBox(image, DlibAlignBox(lm))
                             : AlignFace(image, lm, FaceRecognitionNet::kInputSize);
    if (crop.empty()) return std::vector<float>();
    auto d = w.recognition->RunBgr(crop);
    if (!d.ok()) return d.status();
    return std::vector<float>(d->begin(), d->end());
  }

  PipelineConfig config_;
  std::vector<std::unique_ptr<Worker>> workers_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::vector<Worker*> free_;
};

}  // namespace

Expressions ExpressionsFromFaceApi(const std::array<float, 7>& p) {
  static_assert(FaceExpressionNet::kLabels[1][0] == 'h' && FaceExpressionNet::kLabels[6][0] == 's');
  Expressions e;
  e.neutral = p[0], e.joy = p[1], e.sadness = p[2], e.anger = p[3];
  e.fear = p[4], e.disgust = p[5], e.surprise = p[6];
  return e;
}

const char* AgeGenderModeName(AgeGenderMode m) {
  switch (m) {
    case AgeGenderMode::kOff:
      return "off";
    case AgeGenderMode::kUnknownOnly:
      return "unknown";
    case AgeGenderMode::kAll:
      return "all";
  }
  return "?";
}

absl::StatusOr<AgeGenderMode> ParseAgeGenderMode(std::string_view name) {
  if (name == "off") return AgeGenderMode::kOff;
  if (name == "unknown") return AgeGenderMode::kUnknownOnly;
  if (name == "all") return AgeGenderMode::kAll;
  return absl::InvalidArgumentError(absl::StrCat("unknown age_gender mode '", std::string(name),
                                                 "'; expected off, unknown or all"));
}

const char* IdentityPipelineName(IdentityPipeline p) {
  switch (p) {
    case IdentityPipeline::kClassic:
      return "classic";
    case IdentityPipeline::kDeep:
      return "deep";
    case IdentityPipeline::kFused:
      return "fused";
  }
  return "?";
}

absl::StatusOr<IdentityPipeline> ParseIdentityPipeline(std::string_view name) {
  if (name == "classic") return IdentityPipeline::kClassic;
  if (name == "deep") return IdentityPipeline::kDeep;
  if (name == "fused") return IdentityPipeline::kFused;
  return absl::InvalidArgumentError(absl::StrCat("unknown identity pipeline '", std::string(name),
                                                 "'; expected fused, deep or classic"));
}

absl::StatusOr<std::unique_ptr<FacePipeline>> FacePipeline::Create(const PipelineConfig& config) {
  auto p = std::make_unique<PipelineImpl>(config);
  if (absl::Status s = p->Init(); !s.ok()) return s;
  return std::unique_ptr<FacePipeline>(std::move(p));
}

}  // namespace rubi::faces
