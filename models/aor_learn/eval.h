// The accuracy-vs-actions benchmark, run through the real core: every test
// frame starts a rubi::aor::Episode on the saved model (the same code rubid
// runs); the policy's requested target angle is simulated GERMS-style (the
// nearest frame of the same test track) and fed back with Observe.
#ifndef RUBI_MODELS_AOR_LEARN_EVAL_H_
#define RUBI_MODELS_AOR_LEARN_EVAL_H_

#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "models/aor/belief.h"
#include "models/aor/object_model.h"
#include "models/aor/tracks.h"
#include "models/aor_learn/dataset.h"
#include "models/aor_learn/learners.h"

namespace rubi::aor::learn {

struct EvalRow {
  std::string name;  // table row
  std::shared_ptr<const ObjectModel> model;
  const std::vector<BeliefTrack>* test = nullptr;
  std::string policy;
  BeliefUpdateKind update = BeliefUpdateKind::kNaiveBayes;
  bool non_repeated = true;
  std::vector<bool> object_mask;  // empty: all objects
  // The static OR baseline (table 5.4): every view after the first is a
  // uniformly drawn frame of the track, whatever the policy asked for (the
  // episode is told the angle it was given, as a robot reports where it went).
  bool random_views = false;
};

struct EvalResult {
  std::string name;
  int arm = 0;
  std::vector<double> mean, std;  // after 0..N actions
  int seeds = 0;
  int starts = 0;
  // action_share[n][a]: share of the starts whose action n + 1 was action a
  // (first seed; empty for rows that do not go through Episode). Where a
  // policy sends the wrist explains its accuracy more than the accuracy does.
  std::vector<std::vector<double>> action_share;
  // The spread is over training seeds (AggregateOverRuns of learned rows);
  // otherwise over evaluation seeds (random draws) or none.
  bool over_training_seeds = false;
  // The row's policy is one of the model's learned policies (its spread is
  // over training seeds even where the runs happen to agree).
  bool learned = false;
  // After exactly 3 actions (first seed): for every set of actions taken
  // (bit a = action a), {episodes, correct}. Accuracy after 3 actions depends
  // on which views were fused, not on their order (naive Bayes commutes).
  std::map<int, std::pair<int, int>> set_after3;
};

// Test-track beliefs through the model directory's image classifier
// (ObservationModelRuntime::BeliefFromImage, as rubid computes them).
absl::StatusOr<std::vector<BeliefTrack>> TestBeliefs(const TrackDataset& ds,
                                                     const std::filesystem::path& dir);

EvalRow Row(std::string name, std::shared_ptr<const ObjectModel> model,
            const std::vector<BeliefTrack>* test, std::string policy,
            BeliefUpdateKind update = BeliefUpdateKind::kNaiveBayes, bool non_repeated = true);

// `seeds` runs (seed 1..seeds) for policies whose choices depend on the seed
// (random); one run for the deterministic ones (their std is 0 by
// construction, reported as such).
absl::StatusOr<EvalResult> Evaluate(const EvalRow& row, Arm arm, int max_actions, int seeds);

// The pure-BTS reference row: from every test frame of `arm`, act by
// argmax OnlineBtsQ over the training belief tracks `train` (simulated with
// SimState, the environment Episode implements, not through Episode itself).
absl::StatusOr<EvalResult> EvaluateOnlineBts(const std::string& name, const ObjectModel& m,
                                             const std::vector<BeliefTrack>& train,
                                             const std::vector<BeliefTrack>& test, Arm arm,
                                             int max_actions, const BtsOptions& o);

// Rows of several runs (one per training seed; same names, arms and lengths)
// into one row per (name, arm): mean over runs of each run's mean, std over
// runs (n - 1), seeds = number of runs, over_training_seeds. A row whose means
// are the same in every run (it learns nothing from the training seed:
// random, sequential, infogain) keeps the first run's row and its spread over
// evaluation seeds. Rows missing from a run are an error.
absl::StatusOr<std::vector<EvalResult>> AggregateOverRuns(
    const std::vector<std::vector<EvalResult>>& runs);

std::string ResultsMarkdown(const std::vector<EvalResult>& results);
// Table 4.2: per arm, the fewest actions after which each row's mean accuracy
// reaches each of `levels` ("-": not within the row's length).
std::string StepsToAccuracyMarkdown(const std::vector<EvalResult>& results,
                                    const std::vector<double>& levels);
// Per arm and row (rows with set_after3), the `top` most visited 3-action sets:
// share of the starts and accuracy after 3 actions, labelled by the actions'
// values; then the best set over all rows with at least 2% of a row's starts.
// Open-loop control for the 3-action sets: per arm, the accuracy of naive
// Bayes over the start frame and the frames nearest to each set of `k`
// absolute positions (positions within the model's tolerance of the start are
// not seen twice), averaged over every start of `tracks`; sets best first.
std::string FixedSetsMarkdown(const ObjectModel& m, const std::vector<BeliefTrack>& tracks, int k,
                              const std::string& title);
std::string SetsAfter3Markdown(const std::vector<EvalResult>& results, const ActionSet& actions,
                               int top);
// Per arm, one row per result: the action_share of its first `actions`
// actions as percentages, columns labelled with the actions' values.
std::string ActionShareMarkdown(const std::vector<EvalResult>& results, const ActionSet& actions,
                                int num_actions);
absl::Status WriteResultsCsv(const std::vector<EvalResult>& results,
                             const std::filesystem::path& file);
// Line plot of mean accuracy vs actions for one arm (OpenCV drawing).
absl::Status WriteResultsPlot(const std::vector<EvalResult>& results, int arm,
                              const std::string& title, const std::filesystem::path& file);

}  // namespace rubi::aor::learn

#endif  // RUBI_MODELS_AOR_LEARN_EVAL_H_
