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
// Open-set threshold: the kKeepGenuine quantile of the held-out "genuine" distances of the
// enrolment data (each enrolment feature against its own class trained without it: exact
// leave-one-out for deep and one-person classic, kClassicFolds-fold for classic LR, because LR
// retraining per sample is too slow at enrolment). Without any held-out genuine distance (every
// person has one image) the fallback threshold of the pipeline is used.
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

struct HeldOutDistances {
  std::vector<float> genuine;   // each feature to its own class trained without it
  std::vector<float> impostor;  // each feature to the nearest other class
};
HeldOutDistances HeldOutIdentityDistances(IdentityPipeline pipeline,
                                          const std::vector<LabelledFeature>& enrolled);

}  // namespace rubi::faces

#endif  // RUBI_MODELS_FACES_IDENTITY_H_
