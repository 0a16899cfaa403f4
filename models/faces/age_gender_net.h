// Native age and gender estimate from the pretrained AgeGenderNet of @vladmandic/face-api 1.7.15
// (age_gender_model-weights_manifest.json, fetched by scripts/fetch-face-models.sh), on the same
// backends (net_backend.h) and with the same input conventions as the other face-api nets
// (faceapi_nets.h: a square CV_32FC3 RGB image in [0, 255], HWC).
//
// Architecture (the package's TinyXception with 2 middle blocks, then its classifier head):
// normalise (x - kFaceMeanRgb) / 255; conv 3x3/2 + ReLU; two reduction blocks (separable convs,
// max pool 3x3/2 'same', plus a strided 1x1 "expansion" shortcut); two residual main blocks of
// three separable convs; an exit reduction block; a separable conv to 512 channels + ReLU; 7x7
// average pool; fully connected age (1 value, years) and gender (2 logits, softmax; index 0 =
// male).
//
// Output contract: `age_years` is the network's raw regression output (not clamped: it can be
// below 0 or above 100 on faces unlike its training data); `male_probability` in [0, 1]. The
// package's predictAgeAndGender reports gender = male when male_probability > 0.5 and
// genderProbability = the larger of the two, which Gender()/GenderProbability() reproduce.
// Agreement with the JS library on the same input floats: tests/unit/faceapi_age_agreement_test.cc.
//
// The training data behind the package's weights are adult-dominated web photos; the estimate is
// a rough one (docs/faces-results.md measures it on ORL and Yale, all adults) and no children's
// data was available to check it on children.
//
// Threads and errors: as faceapi_nets.h (one instance serialises its calls; Create fails with
// NotFound / DataLoss / InvalidArgument naming the file and tensor; Run with InvalidArgument for
// a wrong input and Internal if the backend fails).
#ifndef RUBI_MODELS_FACES_AGE_GENDER_NET_H_
#define RUBI_MODELS_FACES_AGE_GENDER_NET_H_

#include <filesystem>
#include <memory>
#include <mutex>
#include <opencv2/core.hpp>

#include "absl/status/statusor.h"
#include "models/faces/net_backend.h"

namespace rubi::faces {

struct AgeGender {
  float age_years = 0.0f;
  float male_probability = 0.0f;
  bool male() const { return male_probability > 0.5f; }
  // Probability of the reported gender (>= 0.5).
  float gender_probability() const { return male() ? male_probability : 1.0f - male_probability; }
};

class AgeGenderNet {
 public:
  static constexpr int kInputSize = 112;

  // Reads <model_dir>/age_gender_model-weights_manifest.json.
  static absl::StatusOr<std::unique_ptr<AgeGenderNet>> Create(
      const std::filesystem::path& model_dir, NetBackend backend = NetBackend::kXnnpack);
  // Raw outputs for a preprocessed 112x112 input: age and the two gender logits' softmax.
  absl::StatusOr<AgeGender> Run(const cv::Mat& rgb112);
  // A face crop (8-bit BGR, grey or BGRA): centred zero padding to a square, then the package's
  // bilinear resize to 112 (preprocess.h), then Run.
  absl::StatusOr<AgeGender> RunBgr(const cv::Mat& face_crop);

 private:
  AgeGenderNet() = default;
  std::unique_ptr<internal::CompiledNet> net_;
  std::mutex mu_;
};

}  // namespace rubi::faces

#endif  // RUBI_MODELS_FACES_AGE_GENDER_NET_H_
