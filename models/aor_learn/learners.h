// Policy learners on belief tracks (the per-frame view beliefs of the
// observation model): deep Q-learning (chapter 4), Belief Tree Search with
// delta-packing + BTS-driven rollouts + LSTM (chapter 6, Algorithm 3) and the
// observation reweighting of eq. 6.15.
//
// The simulated environment is the one rubid's episodes implement: naive Bayes
// fusion with floor kDefaultProbabilityFloor, GERMS-style action simulation
// (the frame of the same track nearest to the clamped target angle) and
// non-repeated visits (a target within model.angle_tolerance of a visited
// angle is not allowed). Reward after each action: +R when the fused argmax is
// the true label, -R otherwise.
#ifndef RUBI_MODELS_AOR_LEARN_LEARNERS_H_
#define RUBI_MODELS_AOR_LEARN_LEARNERS_H_

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "models/aor/object_model.h"
#include "models/aor/tracks.h"

namespace rubi::aor::learn {

using Progress = std::function<void(const std::string&)>;

// One simulated inspection state.
struct SimState {
  const BeliefTrack* track = nullptr;
  size_t frame = 0;
  std::vector<double> visited;
  std::vector<double> log_post;  // max-normalised log posterior
  std::vector<double> posterior;

  void Start(const BeliefTrack* t, size_t f);
  void Observe(size_t f);  // fuse frame f of the same track
  bool Correct() const;    // argmax == track label
};
// Allowed actions from `s` under non-repeated visits.
std::vector<bool> AllowedActions(const ObjectModel& m, const SimState& s);
// Frame reached by action a from s.
size_t ActionFrame(const ObjectModel& m, const SimState& s, int a);

struct DqlOptions {
  int iterations = 4000;  // game plays of length `play_length`
  int play_length = 5;
  int batch = 128;
  int hidden = 64;
  double gamma = 0.9;
  double reward = 10.0;
  double lr = 1e-3;
  uint64_t seed = 1;
};
QNetworkWeights TrainDql(const ObjectModel& m, const std::vector<BeliefTrack>& train,
                         const DqlOptions& o, const Progress& progress = {});

struct BtsOptions {
  double gamma = 0.7;
  double epsilon = 2.0;  // Theorem 1's error bound
  double reward = 10.0;  // R_max
  int max_height = 5;    // cap on Theorem 1's h (the episode budget)
  int max_neighbours = 16;
  // Roots pool Q over delta(b0) (Algorithm 3) but over at least this many
  // nearest training beliefs: with Theorem 1's small delta, delta(b0) is
  // mostly the root alone, and the tree then plans with the hindsight of that
  // one track (which frames will be right), which no policy can learn.
  int pool_nearest = 1;
  // Pool only over training beliefs at the root's wrist angle (within the
  // model's angle_tolerance): an absolute-position action's value depends on
  // where the wrist is, so beliefs elsewhere answer another question.
  bool pool_same_angle = false;
  int rollouts_per_root = 2;
  // Every root_stride-th training frame is a root (1: all of them); the pools
  // still draw on every frame. For timing probes (rubi-train's relative-action
  // BTS at several heights) on a subset of the roots.
  int root_stride = 1;
  // Rollout steps after the root take their Q from OnlineBtsQ at the
  // rollout's live state (the pool_nearest training frames at its wrist angle
  // nearest its fused posterior) instead of the root trees' nearest node. That
  // node mostly lies on the root's own track, so its Q says which of that
  // track's future frames will be right: hindsight again, one level down.
  bool replan = false;
  double softmax_temperature = 0.3;                 // pi(b, a) ~ exp(Q / temperature)
  PolicyInput input = PolicyInput::kRankedContext;  // what the rollouts record
  uint64_t seed = 1;
};
// Theorem 1: delta = eps (1 - gamma)^2 / (2 R), h = ceil(log_gamma((1 - gamma) eps / (2 R))).
double BtsDelta(const BtsOptions& o);
int BtsHeight(const BtsOptions& o);

struct Rollout {
  size_t root_track = 0;  // index of the root's training track
  // rubi::aor::PosteriorContextFeatures after each observation (what the
  // core's LstmPolicy feeds for PolicyInput::kPosteriorContext).
  std::vector<std::vector<float>> inputs;
  std::vector<int> actions;  // action chosen after that observation
  // The distribution the action was drawn from, softmax(Q / T) over allowed
  // actions: the expected one-hot target, so near-equal values share the
  // label. Empty where every allowed action has the same value.
  std::vector<std::vector<float>> targets;
  // Reward after each action (+R correct fused argmax, -R otherwise) and the
  // probability the behaviour policy gave the action taken: what the guided
  // learners of chapter 6 (guided.h) need for returns and eq. 6.12.
  std::vector<float> rewards;
  std::vector<float> behaviour;
};

struct BtsResult {
  std::vector<Rollout> rollouts;
  std::vector<double> root_values;               // per root, V(delta(b0))
  std::vector<std::vector<double>> root_q;       // per root, pooled Q (NaN: not allowed)
  std::vector<std::vector<float>> image_weight;  // eq. 6.15 per track, per frame (>= 0)
  int informative_roots = 0;  // roots whose actions do not all have the same value
  int roots = 0;              // roots expanded (every root_stride-th frame)
  double mean_nodes = 0, max_nodes = 0, ms_per_root = 0;
  int height = 0;
  double delta = 0;
};

// Algorithm 3 with every training frame as a root, then rollouts from every
// root following softmax(Q / T) of the nearest tree node.
BtsResult RunBts(const ObjectModel& m, const std::vector<BeliefTrack>& train, const BtsOptions& o,
                 const Progress& progress = {});

// Online BTS (the pure-BTS upper reference of the benchmark): Q of a live
// state s (any track, e.g. a test track) from trees expanded over hypotheses:
// the o.pool_nearest training frames at s's wrist angle whose single-view
// posterior is nearest (L1) to s's fused posterior, each continuing from s's
// posterior and visited angles with that training track's future frames and
// label. Tree height min(Theorem 1's h, o.max_height, `remaining`). NaN where
// s may not act.
std::vector<double> OnlineBtsQ(const ObjectModel& m, const std::vector<BeliefTrack>& train,
                               const SimState& s, const BtsOptions& o, int remaining);

// Q-values of a hand-made root for tests: expands exactly one image (no
// neighbours) and returns Q per action (NaN where not allowed).
std::vector<double> BtsRootQ(const ObjectModel& m, const std::vector<BeliefTrack>& train,
                             size_t track, size_t frame, const BtsOptions& o);

struct LstmOptions {
  int hidden = 128;
  int layers = 3;
  int epochs = 3;
  int batch = 64;
  double lr = 2e-3;  // Adam; x0.3 over the last quarter of the epochs
  uint64_t seed = 1;
};
struct LstmTrainStats {
  std::vector<double> epoch_loss;  // mean soft cross entropy per epoch
  double imitation = 0;            // ImitationAccuracy on the training rollouts
};
// Input = the rollouts' PosteriorContextFeatures (C + 1 + A).
LstmWeights TrainLstmPolicy(const std::vector<Rollout>& rollouts, int num_labels, int num_actions,
                            PolicyInput input, const LstmOptions& o, const Progress& progress = {},
                            LstmTrainStats* stats = nullptr);
// Fraction of labelled rollout steps at which the network's argmax over the
// allowed actions (the mask is the tail of the features) is one of the
// target's best actions (ties count).
double ImitationAccuracy(const LstmWeights& w, const std::vector<Rollout>& rollouts);

// The features PolicyInput `input` gives the core's learned policies in state s.
std::vector<float> StateFeatures(const ObjectModel& m, const SimState& s, PolicyInput input);

}  // namespace rubi::aor::learn

#endif  // RUBI_MODELS_AOR_LEARN_LEARNERS_H_
