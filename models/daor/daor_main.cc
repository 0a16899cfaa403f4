// rubi-train-daor: trains DAOR (chapter 5) on libtorch, exports it as a
// model directory rubid serves (CNN observation network + Dirichlet alpha +
// Q-network on the eq. 5.9 state), and reports accuracy after 0..N actions
// over training seeds, measured through the serving core (the exported CNN
// on every test image, then rubi::aor::Episode).
//
//   rubi-train-daor --coil ../shared/data/objects/coil20 --out var/daor
//   rubi-train-daor --data DATASET_DIR --out var/daor --seeds 3
//
// Writes OUT/<name> (seed 1, the model to serve), OUT/seeds/<name>-s<k>
// (the other seeds), OUT/daor-results.md and OUT/daor-results.csv. With
// --coil the GERMS-like COIL-20 dataset is built into OUT/coil-dataset (the
// builder rubi-train uses; reused when it is there).
#include <chrono>
#include <fstream>

#include "CLI/CLI.hpp"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "models/aor_learn/coil.h"
#include "models/aor_learn/eval.h"
#include "models/daor/daor_run.h"
#include "spdlog/spdlog.h"

namespace {

namespace fs = std::filesystem;
using namespace rubi::aor;  // NOLINT

double Since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

struct Args {
  fs::path coil, data, out;
  int seeds = 3, eval_seeds = 3, max_actions = 5;
  bool validate = false;
  daor::DaorOptions train;
};

absl::StatusOr<learn::TrackDataset> Dataset(const Args& a) {
  if (!a.data.empty()) return learn::ReadTrackDataset(a.data);
  const fs::path dir = a.out / "coil-dataset";
  std::error_code ec;
  if (fs::exists(dir / "tracks.json", ec)) {
    spdlog::info("daor: reusing the COIL-20 dataset in {}", dir.string());
    return learn::ReadTrackDataset(dir);
  }
  learn::CoilOptions o;
  o.coil_dir = a.coil;
  o.out_dir = dir;
  spdlog::info("daor: building the COIL-20 GERMS-like dataset in {}", dir.string());
  return learn::BuildCoilDataset(o);
}

absl::Status Run(const Args& a) {
  const auto t_all = std::chrono::steady_clock::now();
  if (a.seeds < 1 || a.max_actions < 1) {
    return absl::InvalidArgumentError("--seeds and --max-actions must be >= 1");
  }
  absl::StatusOr<learn::TrackDataset> ds = Dataset(a);
  if (!ds.ok()) return ds.status();
  if (a.validate) {
    // Choices are made here, on held-out training grasps, never on the test set.
    ds = daor::DaorValidationSplit(*ds);
    if (!ds.ok()) return ds.status();
    spdlog::info(
        "daor: --validate: the last training grasp of every object and arm is the "
        "evaluation split; the test tracks are not used");
  }
  // Refuse a dataset the CNN cannot learn from before anything else runs.
  if (absl::Status s = daor::CheckDaorDataset(*ds, a.train); !s.ok()) return s;
  std::vector<std::vector<learn::EvalResult>> runs;
  std::string timings;
  daor::DaorEvalOptions e;
  e.max_actions = a.max_actions;
  e.eval_seeds = a.eval_seeds;
  for (int seed = 1; seed <= a.seeds; ++seed) {
    daor::DaorOptions o = a.train;
    o.seed = static_cast<uint64_t>(seed);
    const fs::path dir =
        seed == 1 ? a.out / o.name : a.out / "seeds" / absl::StrCat(o.name, "-s", seed);
    absl::StatusOr<daor::DaorSeedRun> run = daor::TrainAndEvaluateDaor(
        *ds, o, dir, e, [](const std::string& s) { spdlog::info("{}", s); });
    if (!run.ok()) return run.status();
    timings += run->timing;
    runs.push_back(std::move(run->results));
  }
  absl::StatusOr<std::vector<learn::EvalResult>> agg = learn::AggregateOverRuns(runs);
  if (!agg.ok()) return agg.status();
  const std::string md = absl::StrCat(
      "Accuracy after 0..", a.max_actions, " actions on the ",
      a.validate ? "validation tracks (held-out training grasps)" : "test tracks",
      ", mean (std) over ", a.seeds, " training seeds:\n\n", learn::ResultsMarkdown(*agg), "\n",
      timings, absl::StrFormat("- total wall time %.1f s\n", Since(t_all)));
  std::ofstream(a.out / "daor-results.md") << md;
  if (absl::Status s = learn::WriteResultsCsv(*agg, a.out / "daor-results.csv"); !s.ok()) {
    return s;
  }
  std::printf("%s", md.c_str());
  return absl::OkStatus();
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"rubi-train-daor: DAOR (chapter 5) on libtorch, exported for rubid"};
  Args a;
  auto* coil = app.add_option("--coil", a.coil, "COIL-20 directory (builds the benchmark)");
  auto* data = app.add_option("--data", a.data, "an existing track dataset (tracks.json)");
  coil->excludes(data);
  app.add_option("--out", a.out, "output directory")->required();
  app.add_option("--seeds", a.seeds, "training seeds 1..N")->check(CLI::Range(1, 20));
  app.add_option("--eval-seeds", a.eval_seeds, "seeds of the random-policy rows")
      ->check(CLI::Range(1, 20));
  app.add_option("--max-actions", a.max_actions, "actions per test episode")
      ->check(CLI::Range(1, 30));
  app.add_option("--crop", a.train.crop, "network input side in pixels")->check(CLI::Range(16, 96));
  app.add_option("--warmup-epochs", a.train.warmup_epochs)->check(CLI::Range(0, 200));
  app.add_option("--iterations", a.train.iterations, "joint iterations")
      ->check(CLI::Range(0, 100000));
  app.add_option("--episodes", a.train.episodes, "sequences per iteration")
      ->check(CLI::Range(1, 4096));
  app.add_option("--episode-actions", a.train.episode_actions)->check(CLI::Range(1, 30));
  app.add_option("--min-frames-per-label", a.train.min_frames_per_label)
      ->check(CLI::Range(1, 100000));
  app.add_option("--threads", a.train.threads)->check(CLI::Range(1, 64));
  app.add_option("--td-into-cnn", a.train.td_into_cnn,
                 "share of the TD gradient that reaches the CNN in the joint phase (1: eq. 5.10 as "
                 "written)")
      ->check(CLI::Range(0.0, 1.0))
      ->capture_default_str();
  app.add_flag("--validate", a.validate,
               "evaluate on held-out training grasps (the last of every object and arm) instead "
               "of the test tracks, for choices");
  app.add_option("--name", a.train.name, "model name");
  CLI11_PARSE(app, argc, argv);
  if (a.coil.empty() && a.data.empty()) {
    spdlog::error("give --coil DIR (COIL-20) or --data DIR (a track dataset)");
    return 2;
  }
  std::error_code ec;
  fs::create_directories(a.out, ec);
  const absl::Status st = Run(a);
  if (!st.ok()) {
    spdlog::error("{}", st.ToString());
    return 1;
  }
  return 0;
}
