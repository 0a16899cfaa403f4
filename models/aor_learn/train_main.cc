// rubi-train: datasets, training and the accuracy benchmark for active object
// recognition (docs/aor-learning.md).
//   rubi-train coil  --coil DIR --out DATASET [--seed S]
//   rubi-train train --data DATASET --out OUT [--seed S]
//   rubi-train eval  --data DATASET --out OUT [--seeds 5] [--docs DIR]
//   rubi-train all   --coil DIR | --data DATASET --out OUT [--train-seeds 3] [--no-daor]
//                    (coil + train + eval under every training seed, mean +- std;
//                    DAOR too when built with libtorch, models/daor/daor_run.h)
//   rubi-train make-procedural --out DATASET [--objects N] [--seed S]   (procedural.h)
//   rubi-train germs --germs DIR --out DATASET                         (germs.h)
//   rubi-train seeds --data DATASET --out OUT [--train-seeds 3]  (spread over training seeds)
#include <algorithm>
#include <chrono>
#include <fstream>
#include <map>
#include <optional>
#include <random>

#include "CLI/CLI.hpp"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "models/aor_learn/coil.h"
#include "models/aor_learn/eval.h"
#include "models/aor_learn/germs.h"
#include "models/aor_learn/pipeline.h"
#include "models/aor_learn/procedural.h"
#include "models/aor_learn/train_cli.h"
#include "nlohmann/json.hpp"
#include "spdlog/spdlog.h"
#ifdef RUBI_HAVE_DAOR
#include "models/daor/daor_run.h"
#endif

namespace fs = std::filesystem;
using namespace rubi::aor;
using namespace rubi::aor::learn;
using namespace rubi::aor::learn::cli;

namespace {

#ifdef RUBI_HAVE_DAOR
// Rows sorted by arm (stable: each arm's rows keep their order), as
// ResultsMarkdown wants them after rows of both arms were appended.
void SortByArm(std::vector<EvalResult>* rows) {
  std::stable_sort(rows->begin(), rows->end(),
                   [](const EvalResult& x, const EvalResult& y) { return x.arm < y.arm; });
}
#endif

// Retrains and evaluates under seeds 1..N (each run's own novel-object split;
// validation and the observation-model experiments on seed 1 only when
// `first_extras`), then mean +- std over the training seeds: OUT/seed-K per
// seed, OUT/train_seeds.md and .csv, and with `docs` the plots of the means.
// Built with libtorch (RUBI_HAVE_DAOR) and with a.daor, DAOR too under every
// training seed (OUT/seed-K/coil20-daor; rows of the relative tables).
absl::Status RunSeeds(Args a, bool first_extras) {
  const auto t0 = std::chrono::steady_clock::now();
  const fs::path root = a.out, docs = a.docs;
  std::vector<EvalTables> runs;
  const bool validate = a.validate;
  std::string daor_md;
#ifdef RUBI_HAVE_DAOR
  std::optional<TrackDataset> daor_ds;
  if (a.daor) {
    // A dataset too small for the CNN is refused before anything trains.
    absl::StatusOr<TrackDataset> ds = ReadTrackDataset(a.data);
    if (!ds.ok()) return ds.status();
    if (absl::Status s = daor::CheckDaorDataset(*ds, daor::DaorOptions{}); !s.ok()) {
      return absl::Status(s.code(), absl::StrCat("DAOR (--no-daor skips it): ", s.message()));
    }
    daor_ds = *std::move(ds);
  }
  daor_md = a.daor ? absl::StrCat(
                         "DAOR (chapter 5, models/daor on libtorch): rows `DAOR ...` of the "
                         "relative-action tables, trained under every training seed with "
                         "rubi-train-daor's defaults and evaluated through the serving side (the "
                         "exported CNN on every test image, then Episode on OUT/seed-K/",
                         daor::DaorOptions{}.name, ").\n")
                   : std::string("DAOR: skipped (--no-daor); the tables have no DAOR rows.\n");
#else
  daor_md =
      "DAOR: not built (rubi-train was built without libtorch: CMake found no Torch, see "
      "models/daor/CMakeLists.txt); the tables have no DAOR rows.\n";
#endif
  for (int k = 1; k <= a.train_seeds; ++k) {
    a.seed = static_cast<uint64_t>(k);
    a.out = root / absl::StrCat("seed-", k);
    a.docs = a.out;
    a.validate = first_extras && k == 1 && validate;
    a.ablations = first_extras && k == 1;
    a.relative_bts_probe = first_extras && k == 1;
    Log(absl::StrFormat("seeds: training seed %d/%d (%.0fs elapsed)", k, a.train_seeds, Since(t0)));
    absl::Status st = RunTrain(a);
    if (st.ok()) st = RunEval(a, &runs.emplace_back());
    if (!st.ok()) return st;
#ifdef RUBI_HAVE_DAOR
    if (a.daor) {
      const auto td = std::chrono::steady_clock::now();
      daor::DaorOptions o;
      o.seed = static_cast<uint64_t>(k);
      daor::DaorEvalOptions e;
      e.max_actions = a.max_actions;
      e.eval_seeds = a.seeds;
      e.steps = kStepsActions;
      absl::StatusOr<daor::DaorSeedRun> run =
          daor::TrainAndEvaluateDaor(*daor_ds, o, a.out / o.name, e, Log);
      if (!run.ok()) return run.status();
      EvalTables& t = runs.back();
      t.relative.insert(t.relative.end(), run->results.begin(), run->results.end());
      t.steps.insert(t.steps.end(), run->steps.begin(), run->steps.end());
      SortByArm(&t.relative);
      SortByArm(&t.steps);
      absl::StrAppend(&daor_md, run->timing);
      Log(absl::StrFormat("seeds: DAOR, training seed %d, done (%.1fs)", k, Since(td)));
    }
#endif
  }
  // One table at a time, so that a new table (or row) only needs its name here.
  std::string md = absl::StrCat("mean +- std over training seeds 1..", a.train_seeds,
                                " for learned rows (seeds = N train); rows that do not depend on "
                                "the training seed: training seed 1, spread over evaluation "
                                "seeds (N eval)\n");
  std::vector<EvalResult> all;
  std::vector<std::vector<EvalResult>> agg_tables;
  const std::vector<std::pair<const char*, std::vector<EvalResult> EvalTables::*>> tables = {
      {"", &EvalTables::main},
      {"Novel objects", &EvalTables::novel},
      {"Relative actions", &EvalTables::relative},
      {"Relative actions with revisits, up to 30 actions", &EvalTables::steps}};
  for (const auto& [title, member] : tables) {
    std::vector<std::vector<EvalResult>> per_run;
    for (const auto& r : runs) per_run.push_back(r.*member);
    absl::StatusOr<std::vector<EvalResult>> agg = AggregateOverRuns(per_run);
    if (!agg.ok()) return agg.status();
    if (*title != 0) absl::StrAppend(&md, "\n### ", title, "\n");
    if (member == &EvalTables::relative) absl::StrAppend(&md, "\n", daor_md);
    absl::StrAppend(&md, ResultsMarkdown(*agg));
    if (member == &EvalTables::steps) {
      absl::StrAppend(&md,
                      "\n### Table 4.2: actions needed to reach an accuracy (relative "
                      "actions, revisits, means above)\n",
                      StepsToAccuracyMarkdown(*agg, {0.65, 0.70, 0.75, 0.80, 0.85, 0.90}));
    }
    all.insert(all.end(), agg->begin(), agg->end());
    agg_tables.push_back(*std::move(agg));
  }
  absl::StrAppend(&md, "\n## Training seed 1 only\n", runs[0].first_seed_md);
  std::printf("%s\n", md.c_str());
  std::ofstream(root / "train_seeds.md") << md;
  absl::Status st = WriteResultsCsv(all, root / "train_seeds.csv");
  if (!st.ok()) return st;
  if (!docs.empty()) {
    fs::create_directories(docs);
    st = WritePlots(agg_tables[0], agg_tables[2], agg_tables[3], docs);
    if (!st.ok()) return st;
  }
  Log(absl::StrFormat("seeds: wrote train_seeds.md and .csv in %.1fs", Since(t0)));
  return absl::OkStatus();
}

int Fail(const absl::Status& st) {
  spdlog::error("{}", st.ToString());
  return 1;
}

absl::Status RunCoil(const Args& a, const fs::path& out) {
  CoilOptions o = a.coil_options;
  o.coil_dir = a.coil;
  o.out_dir = out;
  o.seed = a.seed;
  const auto t0 = std::chrono::steady_clock::now();
  const auto photos = ClutterPhotos(o);
  Log(absl::StrCat(
      "coil: ", o.split == CoilSplit::kRotatedGrasps ? "rotated grasps" : "angular range", ", ",
      o.train_grasps, "+", o.test_grasps, " grasps per object and arm, ", photos.size(),
      " clutter photos", photos.empty() ? " (none found: procedural clutter)" : ""));
  absl::StatusOr<TrackDataset> ds = BuildCoilDataset(o);
  if (!ds.ok()) return ds.status();
  Log(absl::StrFormat("coil: %d tracks written to %s in %.1fs", ds->tracks.size(), out.string(),
                      Since(t0)));
  return absl::OkStatus();
}

absl::Status RunProcedural(const Args& a) {
  ProceduralOptions o = a.procedural;
  o.out_dir = a.out;
  o.seed = a.seed;
  const auto t0 = std::chrono::steady_clock::now();
  const auto photos = ProceduralPhotos(o);
  Log(absl::StrCat("procedural: ", o.num_objects, " objects x ", o.train_grasps, "+", o.test_grasps,
                   " grasps per arm x ", o.frames, " frames; ", photos.size(), " clutter photos",
                   photos.empty() ? " (none found: procedural noise)" : ""));
  absl::StatusOr<TrackDataset> ds = BuildProceduralDataset(o, Log);
  if (!ds.ok()) return ds.status();
  Log(absl::StrFormat("procedural: %d tracks written to %s in %.1fs", ds->tracks.size(),
                      a.out.string(), Since(t0)));
  return absl::OkStatus();
}

absl::Status RunGerms(const Args& a) {
  GermsImportOptions o = a.germs;
  o.out_dir = a.out;
  const auto t0 = std::chrono::steady_clock::now();
  absl::StatusOr<TrackDataset> ds = ImportGerms(o, Log);
  if (!ds.ok()) return ds.status();
  Log(absl::StrFormat("germs: %d tracks, %d labels written to %s in %.1fs", ds->tracks.size(),
                      ds->labels.size(), a.out.string(), Since(t0)));
  return absl::OkStatus();
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"rubi-train: datasets, training and benchmarks for active object recognition"};
  app.require_subcommand(1);
  Args a;
  auto* coil = app.add_subcommand("coil", "turn COIL-20 into a GERMS-like image track dataset");
  coil->add_option("--coil", a.coil, "COIL-20 directory (objN__K.png)")->required();
  coil->add_option("--out", a.out, "dataset directory to write")->required();
  coil->add_option("--seed", a.seed, "seed of every nuisance draw");
  auto* train = app.add_subcommand("train", "observation model, DQL, BTS + LSTM, i2, i3");
  train->add_option("--data", a.data, "dataset directory (tracks.json)")->required();
  train->add_option("--out", a.out, "output directory (model-i1, model-i2, model)")->required();
  train->add_option("--seed", a.seed, "training seed");
  auto* eval = app.add_subcommand("eval", "accuracy after 0..N actions for every policy");
  eval->add_option("--data", a.data, "dataset directory")->required();
  eval->add_option("--out", a.out, "the train output directory")->required();
  eval->add_option("--seeds", a.seeds, "evaluation seeds for random policies (>= 5)");
  eval->add_option("--seed", a.seed, "the training seed (fixes the novel-object split)");
  eval->add_option("--docs", a.docs, "where to write the PNG plots (default: --out)");
  auto* all = app.add_subcommand("all", "coil (or an existing --data) + train + eval");
  auto* all_coil = all->add_option("--coil", a.coil, "COIL-20 directory");
  auto* all_data = all->add_option("--data", a.data, "an existing dataset instead of --coil");
  all_coil->excludes(all_data);
  all->add_option("--out", a.out, "output directory")->required();
  all->add_option("--seed", a.seed, "seed");
  all->add_option("--seeds", a.seeds, "evaluation seeds");
  all->add_option("--docs", a.docs, "where to write the PNG plots");
  all->add_option("--train-seeds", a.train_seeds,
                  "training seeds 1..N (OUT/seed-K each; tables over them in OUT/train_seeds.md)")
      ->capture_default_str();
  for (auto* sc : {coil, all}) {
    const std::map<std::string, CoilSplit> splits = {{"rotated-grasps", CoilSplit::kRotatedGrasps},
                                                     {"angular-range", CoilSplit::kAngularRange}};
    sc->add_option("--split", a.coil_options.split,
                   "COIL views of test grasps: rotated-grasps (every grasp its own rotation, "
                   "train even views, test odd) or angular-range (train 0-175, test 180-355 deg)")
        ->transform(CLI::CheckedTransformer(splits, CLI::ignore_case))
        ->default_str("rotated-grasps");
    sc->add_option("--train-grasps", a.coil_options.train_grasps,
                   "COIL training grasps per object and arm")
        ->capture_default_str();
    sc->add_option("--test-grasps", a.coil_options.test_grasps,
                   "COIL test grasps per object and arm")
        ->capture_default_str();
  }
  auto* seeds = app.add_subcommand("seeds", "train + eval under training seeds 1..N, mean +- std");
  seeds->add_option("--data", a.data, "dataset directory")->required();
  seeds->add_option("--out", a.out, "output directory (seed-K per seed)")->required();
  seeds->add_option("--train-seeds", a.train_seeds, "number of training seeds")
      ->capture_default_str();
  seeds->add_option("--seeds", a.seeds, "evaluation seeds for random policies");
  for (auto* sc : {train, all, seeds}) {
    sc->add_option("--lstm-hidden", a.lstm_hidden, "LSTM units per layer (3 layers)");
    sc->add_option("--lstm-epochs", a.lstm_epochs, "LSTM epochs per iteration");
    sc->add_option("--dql-iterations", a.dql_iterations, "DQL game plays");
    sc->add_option("--name", a.name, "model name prefix (NAME-i1, NAME-i2, NAME-i3)")
        ->capture_default_str();
    sc->add_option("--lstm-batch", a.lstm_batch, "LSTM minibatch (rollouts)");
    sc->add_option("--lstm-lr", a.lstm_lr, "LSTM Adam learning rate");
    sc->add_option("--rollouts-per-root", a.rollouts_per_root, "BTS rollouts per training frame");
    sc->add_option("--lstm-input", a.lstm_input,
                   "LSTM input: ranked_context, posterior_context or posterior");
    sc->add_flag("!--no-validate", a.validate,
                 "skip the validation-split LSTMs (held-out grasps, objects, angle blocks)");
    sc->add_flag("--validate-only", a.validate_only,
                 "stop after iteration 1's validation (for policy choices; writes no model)");
    sc->add_option("--bts-temperature", a.bts_temperature,
                   "T of the rollouts' softmax(Q / T) and of the LSTM's soft targets")
        ->capture_default_str();
    sc->add_option("--guide-temperature", a.guide_temperature,
                   "T of the BTS softmax(Q / T) whose rollouts guide GNFQ and ACG")
        ->capture_default_str();
    sc->add_option("--pool-nearest", a.pool_nearest,
                   "BTS roots pool Q over at least this many nearest training beliefs")
        ->capture_default_str();
    sc->add_flag("--pool-same-angle,!--no-pool-same-angle", a.pool_same_angle,
                 "pool only over training beliefs at the root's wrist angle (default)");
    sc->add_flag("--bts-replan,!--no-bts-replan", a.bts_replan,
                 "rollout steps after the root replan BTS from the live belief (online BTS)");
    sc->add_option("--relative-bts-height", a.relative_bts_height,
                   "horizon of BTS on the 10 relative offsets (lstm, gnfq, acg of "
                   "model-i1-relative); 0: none")
        ->check(CLI::Range(0, 5))
        ->capture_default_str();
  }
  train->add_flag("--relative-bts-probe", a.relative_bts_probe,
                  "first time relative BTS on every 48th root at horizons 1..3");
  for (auto* sc : {all, seeds}) {
    sc->add_flag("!--no-daor", a.daor,
                 "skip DAOR (models/daor, libtorch; only in a build that has it)");
  }
  auto* proc = app.add_subcommand(
      "make-procedural", "render procedural toy objects into a GERMS-like image track dataset");
  ProceduralOptions& po = a.procedural;
  proc->add_option("--out", a.out, "dataset directory to write")->required();
  proc->add_option("--seed", a.seed, "seed of the objects and every nuisance draw");
  proc->add_option("--objects", po.num_objects, "number of objects")->capture_default_str();
  proc->add_option("--family-size", po.family_size, "objects per look-alike family")
      ->capture_default_str();
  proc->add_option("--frames", po.frames, "frames per track")->capture_default_str();
  proc->add_option("--train-grasps", po.train_grasps, "training tracks per object and arm")
      ->capture_default_str();
  proc->add_option("--test-grasps", po.test_grasps, "test tracks per object and arm")
      ->capture_default_str();
  proc->add_option("--noise", po.noise_sigma, "sensor noise sigma (grey levels)")
      ->capture_default_str();
  proc->add_option("--photos", po.photo_dir, "clutter photo directory (default: opencv-doc's)");
  auto* germs = app.add_subcommand("germs", "import a GERMS-layout recording directory");
  germs->add_option("--germs", a.germs.germs_dir, "GERMS directory (train.txt, test.txt, tracks)")
      ->required();
  germs->add_option("--out", a.out, "dataset directory to write (tracks.json)")->required();
  germs->add_option("--frame-step", a.germs.frame_step, "keep every n-th annotated frame")
      ->capture_default_str();
  germs
      ->add_option("--max-side", a.germs.max_side,
                   "> 0: write PNG copies scaled to this longest side (boxes scaled too); "
                   "0: reference the original images")
      ->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  const auto t0 = std::chrono::steady_clock::now();
  absl::Status st;
  if (*coil) {
    st = RunCoil(a, a.out);
  } else if (*train) {
    st = RunTrain(a);
  } else if (*eval) {
    st = RunEval(a);
  } else if (*seeds) {
    st = RunSeeds(a, false);
  } else if (*proc) {
    st = RunProcedural(a);
  } else if (*germs) {
    st = RunGerms(a);
  } else {
    if (all_data->count() == 0) {
      a.data = a.out / "dataset";
      st = RunCoil(a, a.data);
    }
    // Every learned row over training seeds 1..--train-seeds (default 3).
    if (st.ok()) st = RunSeeds(a, true);
    if (st.ok()) Log(absl::StrFormat("all: total %.1fs", Since(t0)));
  }
  return st.ok() ? 0 : Fail(st);
}
