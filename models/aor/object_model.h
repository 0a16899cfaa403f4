// Object model: everything the daemon needs to run active-recognition
// episodes for one set of objects - labels, the wrist action set, each arm's
// range, the per-angle observation model used by information gain, the
// Dirichlet parameters of the Dirichlet belief update, and learned policy
// weights.
//
// On disk a model is a directory (docs/object-model-format.md):
//   manifest.json    names, labels, actions, arm ranges, and which array file
//                    holds each tensor
//   *.npy            float32 or float64 arrays, C order (NumPy's .npy v1/v2)
//   MODEL_CARD.md    provenance; free text, not read by the loader
// LoadObjectModel validates every shape against the label and action counts
// and fails with a message naming the file and the problem. SaveObjectModel
// writes a sibling temporary directory and renames it into place, so a reader
// never sees half a model.
//
// An ObjectModel is immutable once loaded and shared (shared_ptr<const>) by
// every episode that uses it; it is safe to read from any thread.
#ifndef RUBI_MODELS_AOR_OBJECT_MODEL_H_
#define RUBI_MODELS_AOR_OBJECT_MODEL_H_

#include <array>
#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "Eigen/Core"
#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace rubi::aor {

enum class Arm : int { kLeft = 0, kRight = 1 };
inline constexpr int kNumArms = 2;
const char* ArmName(Arm arm);  // "left" / "right"

struct AngleRange {
  double min_angle = 0.0;
  double max_angle = 3.14159265358979323846;
  double Clamp(double angle) const;
  bool Contains(double angle, double tolerance) const;
};

enum class ActionKind { kRelative, kAbsolute };

// The wrist action repertoire. Relative actions add an offset to the current
// angle (chapters 4-5: +-pi/64 ... +-pi/4); absolute actions move to a fixed
// position (chapter 6: 5 positions spread over the range). Targets outside
// the range are clamped to its ends.
struct ActionSet {
  ActionKind kind = ActionKind::kRelative;
  std::vector<double> values;  // offsets or positions, radians

  size_t size() const { return values.size(); }
  double TargetAngle(size_t action, double current, const AngleRange& range) const;
  // The action whose effect best explains a move from `from` to `to` (the
  // robot reports where it actually went, which need not be what we asked).
  size_t NearestAction(double from, double to, const AngleRange& range) const;
};

// P(classifier's top label = p | true label = c, wrist angle in bin k), the
// discrete observation model greedy information gain plans with. Bins split
// the arm's range into `num_bins` equal parts.
struct ObservationModel {
  int num_bins = 0;
  int num_labels = 0;
  std::vector<float> probs;  // [bin][true][predicted], each row sums to 1

  int BinOf(double angle, const AngleRange& range) const;
  const float* Row(int bin, int true_label) const {
    return probs.data() + (static_cast<size_t>(bin) * num_labels + true_label) * num_labels;
  }
};

// One Dirichlet per (object, action slot) over the per-view belief vector
// (eq. 5.5). Slot 0 is the first view of an episode (no action taken yet);
// slot a + 1 is the view reached by action a. alpha > 0 everywhere.
struct DirichletParams {
  int num_slots = 0;             // actions + 1
  int num_labels = 0;            // C: objects, and also the belief length
  std::vector<double> alpha;     // [slot][object][label]
  std::vector<double> log_norm;  // [slot][object]: lgamma(sum alpha) - sum lgamma(alpha)

  const double* Alpha(int slot, int object) const {
    return alpha.data() + (static_cast<size_t>(slot) * num_labels + object) * num_labels;
  }
  // Fills log_norm from alpha.
  void ComputeNormalisers();
};

enum class Activation { kLinear, kRelu, kSoftmax };

struct DenseLayer {
  Eigen::MatrixXf weight;  // [out, in]
  Eigen::VectorXf bias;    // [out]
  Activation activation = Activation::kLinear;
};

// What a learned policy reads at each step.
enum class PolicyInput {
  kPosterior,       // the fused posterior over labels (C)
  kDirichletState,  // eq. 5.9: posterior over (object, slot) pairs, then the latest view belief
  // The posterior on a log scale, the wrist angle and the allowed-action mask
  // (C + 1 + A; PosteriorContextFeatures in policy.h): a policy over absolute
  // positions must know where the wrist is and what is left to see.
  kPosteriorContext,
  // The same with the log posterior sorted in decreasing order: the belief's
  // shape (how sure, how many rivals) without which labels, so that what the
  // policy learns carries over to views and objects it was not trained on.
  kRankedContext,
};

// Q-network (chapter 4): features -> dense layers -> one value per action.
struct QNetworkWeights {
  PolicyInput input = PolicyInput::kPosterior;
  std::vector<DenseLayer> layers;
};

// Stacked LSTM + linear read-out (chapter 6: 3 x 128 + softmax). Gate order
// in the stacked matrices is input, forget, cell, output (PyTorch's order).
struct LstmWeights {
  struct Layer {
    Eigen::MatrixXf w_ih;  // [4H, in]
    Eigen::MatrixXf w_hh;  // [4H, H]
    Eigen::VectorXf bias;  // [4H] (b_ih + b_hh folded together)
  };
  PolicyInput input = PolicyInput::kPosterior;
  int hidden = 0;
  std::vector<Layer> layers;
  DenseLayer readout;  // [actions, H]
};

struct LearnedPolicy {
  enum class Kind { kQNetwork, kLstm };
  Kind kind = Kind::kQNetwork;
  std::string description;
  std::shared_ptr<const QNetworkWeights> qnet;  // kind == kQNetwork
  std::shared_ptr<const LstmWeights> lstm;      // kind == kLstm
};

struct ObjectModel {
  std::string name;
  std::string description;
  std::string provenance;  // e.g. "simulated", "trained on COIL-20 ..."
  std::vector<std::string> labels;
  ActionSet actions;
  std::array<AngleRange, kNumArms> arm_range;
  double angle_tolerance = 0.01;  // radians; "already visited" and range slack
  // Per arm; absent for an arm when the model has none (infogain then refuses).
  std::array<std::optional<ObservationModel>, kNumArms> observation;
  std::optional<DirichletParams> dirichlet;
  std::map<std::string, LearnedPolicy> learned_policies;
  std::string default_policy = "random";

  int num_labels() const { return static_cast<int>(labels.size()); }
  // Checks every shape and value (finite, alpha > 0, rows sum to 1 within
  // 1e-3, ranges ordered, names unique); the message names the part at fault.
  absl::Status Validate() const;
  // Built-in policy names ("random", "sequential", and "infogain" when an
  // observation model exists) followed by the learned ones.
  std::vector<std::string> PolicyNames() const;
};

// Loads and validates a model directory. The model's name defaults to the
// directory's name when the manifest has none.
absl::StatusOr<std::shared_ptr<const ObjectModel>> LoadObjectModel(
    const std::filesystem::path& dir);

// Validates `model` and writes it to `dir` atomically (temporary sibling +
// rename; an existing directory is replaced). `model_card` becomes
// MODEL_CARD.md.
absl::Status SaveObjectModel(const ObjectModel& model, const std::filesystem::path& dir,
                             const std::string& model_card);

}  // namespace rubi::aor

#endif  // RUBI_MODELS_AOR_OBJECT_MODEL_H_
