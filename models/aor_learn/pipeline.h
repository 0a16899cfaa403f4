// The rubi-train pipeline pieces: image features per track, the observation
// model fit with out-of-fold beliefs, the ObjectModel (actions, observation
// confusion per angle bin, Dirichlet parameters) and atomic model directories
// holding both the ObjectModel and the image classifier.
#ifndef RUBI_MODELS_AOR_LEARN_PIPELINE_H_
#define RUBI_MODELS_AOR_LEARN_PIPELINE_H_

#include <filesystem>
#include <string>
#include <vector>

#include "Eigen/Core"
#include "absl/status/statusor.h"
#include "models/aor/object_model.h"
#include "models/aor/tracks.h"
#include "models/aor_learn/dataset.h"
#include "models/aor_learn/learners.h"
#include "models/aor_learn/observation.h"

namespace rubi::aor::learn {

// Features of every frame, one matrix [frames, D] per track (dataset order).
// Errors name the image file (missing, corrupt, NaN features).
absl::StatusOr<std::vector<Eigen::MatrixXf>> ComputeFeatures(const TrackDataset& ds,
                                                             const Progress& progress = {});

struct ObservationFitOptions {
  int pca_components = 80;
  int folds = 3;
  // Out-of-fold by wrist-angle block (each fold holds out a third of the
  // range, so its frames are views the fold's classifier never saw, as test
  // views are); false: by training track (grasp).
  bool fold_by_angle = true;
  LogRegOptions lr;
};

struct ObservationFit {
  ObservationClassifier classifier;
  std::vector<BeliefTrack> train;               // out-of-fold beliefs, training tracks
  std::vector<BeliefTrack> test;                // final classifier's beliefs, test tracks
  std::vector<size_t> train_index, test_index;  // dataset track index of each
  double oof_accuracy = 0, test_accuracy = 0, temperature = 1, oof_nll_t1 = 0, oof_nll_t = 0;
};

// `pca` empty: fitted here on training features (and returned in the fit).
// `weights` (per training track, per frame; empty: all 1) weight the cross
// entropy (eq. 6.15 retraining).
ObservationFit FitObservation(const TrackDataset& ds, const std::vector<Eigen::MatrixXf>& feats,
                              const Pca* pca, const std::vector<std::vector<float>>& weights,
                              const ObservationFitOptions& o);

// Chapter 6's 5 absolute positions, or chapters 4-5's 10 relative offsets.
ActionSet MakeActions(bool absolute);

struct ModelBuildOptions {
  bool absolute_actions = true;
  int obs_bins = 8;
  bool fit_dirichlet = true;
  std::string name = "coil20-aor";
};
// Object model from out-of-fold training beliefs (no policies yet).
ObjectModel BuildObjectModel(const TrackDataset& ds, const std::vector<BeliefTrack>& train,
                             const ModelBuildOptions& o);

// SaveObjectModel into a staging directory, then the classifier files, then
// one rename: `dir` is the old model or the new one, never half of either.
absl::Status SaveModelDir(const ObjectModel& model, const ObservationClassifier& classifier,
                          const std::filesystem::path& dir, const std::string& card);

}  // namespace rubi::aor::learn

#endif  // RUBI_MODELS_AOR_LEARN_PIPELINE_H_
