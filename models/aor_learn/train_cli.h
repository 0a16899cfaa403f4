// rubi-train's command implementations shared by train_main.cc (the CLI)
// and train_run.cc (train, eval): the parsed arguments and the runs.
#ifndef RUBI_MODELS_AOR_LEARN_TRAIN_CLI_H_
#define RUBI_MODELS_AOR_LEARN_TRAIN_CLI_H_

#include <chrono>
#include <filesystem>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "models/aor_learn/coil.h"
#include "models/aor_learn/eval.h"
#include "models/aor_learn/germs.h"
#include "models/aor_learn/procedural.h"

namespace rubi::aor::learn::cli {

namespace fs = std::filesystem;

struct Args {
  fs::path coil = "../shared/data/objects/coil20", data, out;
  uint64_t seed = 1;
  int seeds = 5;
  int train_seeds = 3;  // `seeds`: retrain under seeds 1..train_seeds
  int lstm_hidden = 128, lstm_epochs = 3, dql_iterations = 4000, max_actions = 5;
  int lstm_batch = 64, rollouts_per_root = 2, pool_nearest = 32;
  double lstm_lr = 2e-3, bts_temperature = 0.3;
  // GNFQ / ACG rollouts: BTS softmax(Q / T); 10 (= R) chosen on held-out grasps
  // (docs/aor-results.md, "Choices on validation data").
  double guide_temperature = 10.0;
  bool validate = true, validate_only = false, pool_same_angle = true, bts_replan = false;
  // BTS on the 10 relative offsets (train: lstm, gnfq and acg of
  // model-i1-relative): Theorem 1's h capped at this horizon (the tree's leaf
  // value past it is the last reward, as at every height); 0: no relative BTS.
  int relative_bts_height = 2;
  // train: time relative BTS on every 48th root at horizons 1..3 first (the
  // cost that bounds relative_bts_height; `all` does it on training seed 1).
  bool relative_bts_probe = false;
  // all / seeds: also train and evaluate DAOR (models/daor) under every
  // training seed, rows of the relative tables; only when rubi-train was
  // built with libtorch (RUBI_HAVE_DAOR).
  bool daor = true;
  // eval: also the observation-model experiments of docs/aor-results.md
  // (Dirichlet refits, accuracy by wrist position); `all` runs them once.
  bool ablations = true;
  std::string lstm_input = "ranked_context";
  fs::path docs;
  std::string name = "coil20-aor";  // model name prefix: NAME-i1, NAME-i2, NAME-i3
  CoilOptions coil_options;         // `coil`, `all --coil`: split and grasps
  ProceduralOptions procedural;
  GermsImportOptions germs;
};

// Table 4.2's horizon: relative actions with revisits, up to this many actions.
inline constexpr int kStepsActions = 30;

void Log(const std::string& s);
double Since(std::chrono::steady_clock::time_point t);
// 60/40 object split of the novel-object experiment: true = novel.
std::vector<bool> NovelMask(int C, uint64_t seed);
absl::Status RunTrain(const Args& a);
// What one eval computed, by table; `first_seed_md` holds the tables that are
// not aggregated over training seeds (where the wrist goes, the experiments).
struct EvalTables {
  std::vector<EvalResult> main, novel, relative, steps;
  std::string first_seed_md;
};
// Fills `out` when not null.
absl::Status RunEval(const Args& a, EvalTables* out = nullptr);
// The accuracy plots of the main, relative and 30-step tables (steps_res may
// be empty) into dst/aor-*.png.
absl::Status WritePlots(const std::vector<EvalResult>& results,
                        const std::vector<EvalResult>& rel_res,
                        const std::vector<EvalResult>& steps_res, const fs::path& dst);

}  // namespace rubi::aor::learn::cli

#endif  // RUBI_MODELS_AOR_LEARN_TRAIN_CLI_H_
