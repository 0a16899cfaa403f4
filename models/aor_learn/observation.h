// The image observation model: object crop -> HOG + intensity thumbnail ->
// PCA (whitened) -> multinomial logistic regression -> temperature -> chapter
// 6's class-normalised likelihood, renormalised into a view belief.
//
// Training (ObservationTrainer) works on feature matrices so the trainer can
// refit cheaply (out-of-fold folds, eq. 6.15 reweighting). Inference
// (ObservationModelRuntime) is what rubid calls: it reads
// <model_dir>/observation_classifier.json and the obs_*.npy arrays it names
// (docs/aor-learning.md "Observation classifier files"):
//   {"format": "rubi.observation_classifier", "version": 1,
//    "labels": [...], "crop_size": 64, "features": "hog64+thumb8",
//    "temperature": T, "pca_mean": "obs_pca_mean.npy"           [D]
//    "pca_projection": "obs_pca_projection.npy"                 [K, D] (whitening folded in)
//    "lr_weight": "obs_lr_weight.npy" [C, K], "lr_bias": "obs_lr_bias.npy" [C],
//    "class_mass": "obs_class_mass.npy" [C]}
// belief = normalise(softmax((W z + b) / T) / class_mass), z = P (f - mean).
// A runtime is immutable after Create and safe to share between threads
// (HOG descriptors are created per call).
//
// DAOR (chapter 5, rubi-train-daor) writes the same file with
//   "features": "cnn", "labels": [...], "temperature": T (optional, 1),
//   "network": {...}   a ConvNet (models/aor/cnn.h) ending in C logits
// belief = softmax(logits / T) of the network on CnnCrop of the image.
#ifndef RUBI_MODELS_AOR_LEARN_OBSERVATION_H_
#define RUBI_MODELS_AOR_LEARN_OBSERVATION_H_

#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "Eigen/Core"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "models/aor/cnn.h"
#include "opencv2/core.hpp"

namespace rubi::aor::learn {

inline constexpr int kCropSize = 64;

// Features of the object crop (box clipped to the image; whole image when
// absent). InvalidArgument for an empty image or a box outside it.
absl::StatusOr<Eigen::VectorXf> ImageFeatures(const cv::Mat& bgr, std::optional<cv::Rect> box);

struct Pca {
  Eigen::VectorXf mean;        // [D]
  Eigen::MatrixXf projection;  // [K, D]; rows are whitened principal axes
  Eigen::MatrixXf Apply(const Eigen::MatrixXf& x) const;  // x: [N, D] -> [N, K]
};
// Fits on the rows of x (at most max_rows of them, evenly spaced).
Pca FitPca(const Eigen::MatrixXf& x, int components, int max_rows = 2500);

struct LogReg {
  Eigen::MatrixXf weight;                                  // [C, K]
  Eigen::VectorXf bias;                                    // [C]
  Eigen::MatrixXf Logits(const Eigen::MatrixXf& z) const;  // [N, C]
};

struct LogRegOptions {
  double l2 = 1e-3;
  int iterations = 300;
  double learning_rate = 0.5;
};
// Weighted mean cross entropy + l2/2 |W|^2 and its gradient (for tests).
double LogRegLoss(const LogReg& m, const Eigen::MatrixXf& z, const std::vector<int>& y,
                  const std::vector<float>& w, double l2, LogReg* grad);
// Nesterov-accelerated full-batch gradient descent. `w` empty: all ones.
LogReg TrainLogReg(const Eigen::MatrixXf& z, const std::vector<int>& y, int num_classes,
                   const std::vector<float>& w, const LogRegOptions& options);

// Row-wise softmax of logits / t.
Eigen::MatrixXf Softmax(const Eigen::MatrixXf& logits, double t);
double MeanNll(const Eigen::MatrixXf& logits, const std::vector<int>& y, double t);
// The temperature minimising MeanNll (golden section on log t in [-3, 3]).
double FitTemperature(const Eigen::MatrixXf& logits, const std::vector<int>& y);

// Chapter 6: divide each class column by its total over the training images
// (class_mass) and renormalise each row.
Eigen::MatrixXf ClassNormalised(const Eigen::MatrixXf& probs, const Eigen::VectorXf& class_mass);

struct ObservationClassifier {
  std::vector<std::string> labels;
  Pca pca;
  LogReg lr;
  double temperature = 1.0;
  Eigen::VectorXf class_mass;  // [C]

  // [N, D] features -> [N, C] view beliefs.
  Eigen::MatrixXf Beliefs(const Eigen::MatrixXf& features) const;
};

// Writes observation_classifier.json + obs_*.npy into `dir` (which must exist).
absl::Status SaveObservationClassifier(const ObservationClassifier& c,
                                       const std::filesystem::path& dir);

// The ConvNet's input for one image: the box (clipped to the image; whole
// image when absent, at least 4x4 pixels) converted to grey (1 channel) or
// kept BGR (3), resized to input.height x input.width (INTER_AREA) and scaled
// to [0, 1], in [channels, height, width] order. rubi-train-daor trains on
// exactly these tensors. InvalidArgument as ImageFeatures.
absl::StatusOr<std::vector<float>> CnnCrop(const cv::Mat& bgr, std::optional<cv::Rect> box,
                                           const CnnShape& input);

// Writes observation_classifier.json ("features": "cnn") and the network's
// arrays (obs_cnn_l*.npy) into `dir`, which must exist.
absl::Status SaveCnnClassifier(const std::vector<std::string>& labels, const ConvNet& net,
                               double temperature, const std::filesystem::path& dir);

class ObservationModelRuntime {
 public:
  // NotFound when the directory has no observation_classifier.json; other
  // errors name the file and the problem (shapes, NaN, bad temperature).
  static absl::StatusOr<std::unique_ptr<ObservationModelRuntime>> Create(
      const std::filesystem::path& model_dir);
  // View belief (length C, sums to 1) for one image and optional object box.
  absl::StatusOr<std::vector<float>> BeliefFromImage(const cv::Mat& bgr,
                                                     std::optional<cv::Rect> box) const;
  // For a CNN classifier only `labels` is set.
  const ObservationClassifier& classifier() const { return c_; }
  // The DAOR network; nullptr for the HOG + PCA + logistic-regression kind.
  const ConvNet* cnn() const { return cnn_ ? &*cnn_ : nullptr; }

 private:
  ObservationClassifier c_;
  std::optional<ConvNet> cnn_;
  absl::Status LoadCnn(const nlohmann::json& j, const std::filesystem::path& model_dir);
  double cnn_temperature_ = 1.0;
};

}  // namespace rubi::aor::learn

#endif  // RUBI_MODELS_AOR_LEARN_OBSERVATION_H_
