// Building blocks of TrainIdentityClassifier (pipeline.h), exposed for tests and the evaluation
// tool. Everything is deterministic (no random initialisation; fixed iteration order).
//
// Classic: PCA (Gram-matrix eigendecomposition, keeps the fewest components reaching
// kPcaVariance of the variance, at most n-1) -> multinomial logistic regression with L2 on the
// weights (not the bias), minimised by L-BFGS. Distance = 1 - top posterior. With one person the
// posterior is always 1, so the classic classifier then uses the Euclidean distance to the person's
// mean in PCA space instead.
// Deep: per-person mean descriptor, distance = Euclidean distance to the nearest mean.
//
// Fused: the feature is the deep descriptor (kDeepDims values) followed by the classic feature;
// each part is trained as above, and the distance to a class is the mean of the two parts'
// distances, each divided by its scale (FusionScales: the kKeepGenuine quantile of that part's
// held-out genuine distances), so 1 means "at the part's own old threshold".
//
// Open-set threshold (CalibrateOpenSetThreshold, OpenSetCalibration in pipeline.h): from the
// held-out distances of the enrolment data - "genuine": each enrolment feature against its own
// class trained without it; "impostor": the same feature against the nearest other class (exact
// leave-one-out for deep and one-person classic, kClassicFolds-fold for classic LR, because LR
// retraining per sample is too slow at enrolment; fused: both, on the same samples). Without any
// held-out genuine distance (every person has one image) the fallback threshold of the pipeline
// is used; without impostors (one person) the genuine quantile alone.
#ifndef RUBI_MODELS_FACES_IDENTITY_H_
#define RUBI_MODELS_FACES_IDENTITY_H_

#include <Eigen/Dense>
#include <string>
#include <vector>

#include "models/faces/pipeline.h"

namespace rubi::faces {

inline constexpr double kPcaVariance = 0.95;
inline constexpr double kKeepGenuine = 0.95;
inline constexpr int kClassicFolds = 5;
inline constexpr double kSoftmaxL2 = 1e-4;
inline constexpr float kDeepFallbackThreshold = 0.6f;     // dlib's "same person" distance
inline constexpr float kClassicFallbackThreshold = 0.5f;  // top posterior below 0.5
inline constexpr float kFusedFallbackThreshold = 1.0f;    // both parts at their scale
// OpenSetCalibration::toward_impostors of each pipeline's default (tuning: docs/faces-results.md).
// rubi-faces-openset's tuning split chose these (the old rule was 0 for every pipeline); deep,
// the only one meeting the goal there, is the default pipeline.
inline constexpr double kClassicTowardImpostors = 0.45;
inline constexpr double kDeepTowardImpostors = 0.35;
inline constexpr double kFusedTowardImpostors = 0.55;
inline constexpr int kDeepDims = 128;  // the descriptor part of a fused feature

struct Pca {
  Eigen::VectorXd mean;
  Eigen::MatrixXd basis;  // d x k, orthonormal columns
  Eigen::VectorXd scale;  // k: 1 / sqrt(eigenvalue / n) (projections get unit variance)
  Eigen::VectorXd Project(const Eigen::VectorXd& x) const;
};
// Rows of `x` are samples. Keeps components up to `variance` of the total, at most max_components.
Pca FitPca(const Eigen::MatrixXd& x, double variance, int max_components);

struct SoftmaxModel {
  Eigen::MatrixXd w;  // classes x (k + 1); last column is the bias
  Eigen::VectorXd Posterior(const Eigen::VectorXd& z) const;
};
// labels in [0, classes). Deterministic L-BFGS from zero weights.
SoftmaxModel FitSoftmax(const Eigen::MatrixXd& z, const std::vector<int>& labels, int classes,
                        double l2, int max_iterations = 300);

// The `keep` quantile (linear interpolation) of `genuine`; `fallback` when empty.
float CalibrateThreshold(std::vector<float> genuine, double keep, float fallback);

struct FusionScales {
  float deep = 1.0f, classic = 1.0f;
};
// Per class: (deep / scales.deep + classic / scales.classic) / 2.
Eigen::VectorXd FuseDistances(const Eigen::VectorXd& deep, const Eigen::VectorXd& classic,
                              const FusionScales& scales);

struct HeldOutDistances {
  std::vector<float> genuine;   // each feature to its own class trained without it
  std::vector<float> impostor;  // each feature to the nearest other class
};
HeldOutDistances HeldOutIdentityDistances(IdentityPipeline pipeline,
                                          const std::vector<LabelledFeature>& enrolled);

// Each pipeline's calibration when IdentityTrainOptions::calibration is unset.
OpenSetCalibration DefaultCalibration(IdentityPipeline pipeline);

// The open-set threshold from held-out distances (see the top and OpenSetCalibration).
float CalibrateOpenSetThreshold(const HeldOutDistances& held_out, float fallback,
                                const OpenSetCalibration& calibration);

}  // namespace rubi::faces

#endif  // RUBI_MODELS_FACES_IDENTITY_H_
