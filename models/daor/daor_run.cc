// One DAOR training seed: train, export, evaluate through the serving side.
#include "models/daor/daor_run.h"

#include <chrono>
#include <map>
#include <memory>
#include <utility>

#include "absl/strings/str_format.h"
#include "models/aor/object_model.h"
#include "models/daor/daor.h"

namespace rubi::aor::daor {
namespace {

double Since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

}  // namespace

absl::StatusOr<DaorSeedRun> TrainAndEvaluateDaor(const learn::TrackDataset& ds,
                                                 const DaorOptions& o,
                                                 const std::filesystem::path& dir,
                                                 const DaorEvalOptions& e,
                                                 const learn::Progress& progress) {
  if (e.max_actions < 1 || e.eval_seeds < 1 || e.steps < 0) {
    return absl::InvalidArgumentError(
        "DAOR evaluation: max_actions and eval_seeds must be >= 1, steps >= 0");
  }
  DaorSeedRun run;
  const auto t0 = std::chrono::steady_clock::now();
  absl::StatusOr<DaorTrained> t = TrainDaor(ds, o, progress);
  if (!t.ok()) return t.status();
  run.train_seconds = Since(t0);
  run.warmup_seconds = t->warmup_seconds;
  run.joint_seconds = t->joint_seconds;
  run.train_accuracy = t->train_accuracy;
  std::error_code ec;
  if (!dir.parent_path().empty()) std::filesystem::create_directories(dir.parent_path(), ec);
  const std::string card = absl::StrFormat(
      "# %s\n\nDAOR (dissertation chapter 5) trained on libtorch on %s, seed %d: a "
      "%dx%d grey-crop CNN, a Dirichlet belief layer over %d action slots and a Q-network on "
      "the eq. 5.9 state, trained jointly (cross entropy + TD, eq. 5.10; alpha by eq. 5.11).\n\n"
      "- warm-up %d epochs (%.1f s), joint %d iterations x %d sequences of %d actions "
      "(%.1f s), %d threads\n- single-view accuracy on the training frames: %.3f\n",
      o.name, ds.dir.string(), o.seed, o.crop, o.crop, t->model.actions.size() + 1, o.warmup_epochs,
      t->warmup_seconds, o.iterations, o.episodes, o.episode_actions, t->joint_seconds, o.threads,
      t->train_accuracy);
  if (absl::Status s = SaveDaorModelDir(*t, dir, card); !s.ok()) return s;
  // Everything below goes through the serving side: the exported files.
  const auto t1 = std::chrono::steady_clock::now();
  absl::StatusOr<std::shared_ptr<const ObjectModel>> model = LoadObjectModel(dir);
  if (!model.ok()) return model.status();
  absl::StatusOr<std::vector<BeliefTrack>> test = learn::TestBeliefs(ds, dir);
  if (!test.ok()) return test.status();
  const std::vector<learn::EvalRow> rows = {
      learn::Row(kDaorRow, *model, &*test, "daor", BeliefUpdateKind::kDirichlet),
      learn::Row(kDaorRandomDirichletRow, *model, &*test, "random", BeliefUpdateKind::kDirichlet),
      learn::Row(kDaorRandomNbRow, *model, &*test, "random", BeliefUpdateKind::kNaiveBayes),
      learn::Row(kDaorSequentialNbRow, *model, &*test, "sequential", BeliefUpdateKind::kNaiveBayes),
  };
  for (int arm = 0; arm < kNumArms; ++arm) {
    for (const learn::EvalRow& r : rows) {
      absl::StatusOr<learn::EvalResult> res =
          learn::Evaluate(r, static_cast<Arm>(arm), e.max_actions, e.eval_seeds);
      if (!res.ok()) return res.status();
      res->learned = true;  // every row depends on the training seed (the CNN)
      run.results.push_back(*std::move(res));
    }
    if (e.steps > 0) {
      learn::EvalRow r = learn::Row(kDaorRevisitsRow, *model, &*test, "daor",
                                    BeliefUpdateKind::kDirichlet, /*non_repeated=*/false);
      absl::StatusOr<learn::EvalResult> res =
          learn::Evaluate(r, static_cast<Arm>(arm), e.steps, e.eval_seeds);
      if (!res.ok()) return res.status();
      res->learned = true;
      run.steps.push_back(*std::move(res));
    }
  }
  run.eval_seconds = Since(t1);
  run.timing = absl::StrFormat(
      "- seed %d: training %.1f s (warm-up %.1f s, joint %.1f s), evaluation %.1f s; single view "
      "on the training frames %.3f\n",
      o.seed, run.train_seconds, run.warmup_seconds, run.joint_seconds, run.eval_seconds,
      run.train_accuracy);
  if (progress) {
    progress(
        absl::StrFormat("daor: seed %d: trained in %.1f s, evaluated in %.1f s; DAOR left "
                        "arm %.3f -> %.3f",
                        o.seed, run.train_seconds, run.eval_seconds, run.results[0].mean.front(),
                        run.results[0].mean.back()));
  }
  return run;
}

absl::StatusOr<learn::TrackDataset> DaorValidationSplit(const learn::TrackDataset& ds) {
  learn::TrackDataset v = ds;
  v.tracks.clear();
  std::map<std::pair<int, int>, std::vector<size_t>> grasps;  // (label, arm) -> training tracks
  for (size_t i = 0; i < ds.tracks.size(); ++i) {
    const learn::ImageTrack& t = ds.tracks[i];
    if (t.split == learn::Split::kTrain) grasps[{t.label, static_cast<int>(t.arm)}].push_back(i);
  }
  for (const auto& [key, idx] : grasps) {
    if (idx.size() < 2) {
      return absl::FailedPreconditionError(absl::StrFormat(
          "dataset %s: label '%s', %s arm has %d training grasp(s); a validation split needs at "
          "least 2",
          ds.dir.string(), ds.labels[key.first], ArmName(static_cast<Arm>(key.second)),
          idx.size()));
    }
  }
  for (size_t i = 0; i < ds.tracks.size(); ++i) {
    const learn::ImageTrack& t = ds.tracks[i];
    if (t.split != learn::Split::kTrain) continue;
    v.tracks.push_back(t);
    if (grasps[{t.label, static_cast<int>(t.arm)}].back() == i) {
      v.tracks.back().split = learn::Split::kTest;
    }
  }
  return v;
}

}  // namespace rubi::aor::daor
