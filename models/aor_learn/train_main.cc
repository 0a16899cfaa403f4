// rubi-train: datasets, training and the accuracy benchmark for active object
// recognition (docs/aor-learning.md).
//   rubi-train coil  --coil DIR --out DATASET [--seed S]
//   rubi-train train --data DATASET --out OUT [--seed S]
//   rubi-train eval  --data DATASET --out OUT [--seeds 5] [--docs DIR]
//   rubi-train all   --coil DIR | --data DATASET --out OUT [--seed S]  (coil + train + eval)
//   rubi-train make-procedural --out DATASET [--objects N] [--seed S]   (procedural.h)
//   rubi-train germs --germs DIR --out DATASET                         (germs.h)
#include <chrono>
#include <fstream>
#include <random>

#include "CLI/CLI.hpp"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "models/aor_learn/coil.h"
#include "models/aor_learn/eval.h"
#include "models/aor_learn/germs.h"
#include "models/aor_learn/pipeline.h"
#include "models/aor_learn/procedural.h"
#include "models/aor_learn/validation.h"
#include "nlohmann/json.hpp"
#include "spdlog/spdlog.h"

namespace fs = std::filesystem;
using namespace rubi::aor;
using namespace rubi::aor::learn;

namespace {

struct Args {
  fs::path coil = "../shared/data/objects/coil20", data, out;
  uint64_t seed = 1;
  int seeds = 5;
  int lstm_hidden = 128, lstm_epochs = 3, dql_iterations = 4000, max_actions = 5;
  int lstm_batch = 64, rollouts_per_root = 2;
  double lstm_lr = 2e-3;
  bool validate = true;
  std::string lstm_input = "ranked_context";
  fs::path docs;
  std::string name = "coil20-aor";  // model name prefix: NAME-i1, NAME-i2, NAME-i3
  ProceduralOptions procedural;
  GermsImportOptions germs;
};

void Log(const std::string& s) { spdlog::info("{}", s); }

double Since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

int Fail(const absl::Status& st) {
  spdlog::error("{}", st.ToString());
  return 1;
}

absl::Status RunCoil(const Args& a, const fs::path& out) {
  CoilOptions o;
  o.coil_dir = a.coil;
  o.out_dir = out;
  o.seed = a.seed;
  const auto t0 = std::chrono::steady_clock::now();
  const auto photos = ClutterPhotos(o);
  Log(absl::StrCat("coil: ", photos.size(), " clutter photos",
                   photos.empty() ? " (none found: procedural clutter)" : ""));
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

std::vector<bool> NovelMask(int C, uint64_t seed) {
  // 60/40 object split: true = novel (held out from policy training).
  std::vector<int> idx(C);
  for (int i = 0; i < C; ++i) idx[i] = i;
  std::mt19937_64 rng(seed + 606);
  std::shuffle(idx.begin(), idx.end(), rng);
  std::vector<bool> novel(C, false);
  for (int i = 0; i < C * 2 / 5; ++i) novel[idx[i]] = true;
  return novel;
}

absl::Status RunTrain(const Args& a) {
  const auto t0 = std::chrono::steady_clock::now();
  absl::StatusOr<TrackDataset> ds = ReadTrackDataset(a.data);
  if (!ds.ok()) return ds.status();
  Log(absl::StrFormat("data: %d tracks, %d labels (%.1fs)", ds->tracks.size(), ds->labels.size(),
                      Since(t0)));
  absl::StatusOr<std::vector<Eigen::MatrixXf>> feats = ComputeFeatures(*ds, Log);
  if (!feats.ok()) return feats.status();
  fs::create_directories(a.out);
  const int C = static_cast<int>(ds->labels.size());
  ObservationFitOptions fo;
  ModelBuildOptions mo;
  BtsOptions bo;
  bo.seed = a.seed;
  bo.rollouts_per_root = a.rollouts_per_root;
  bo.input = a.lstm_input == "posterior"           ? PolicyInput::kPosterior
             : a.lstm_input == "posterior_context" ? PolicyInput::kPosteriorContext
                                                   : PolicyInput::kRankedContext;
  LstmOptions lo;
  lo.batch = a.lstm_batch;
  lo.lr = a.lstm_lr;
  lo.seed = a.seed;
  lo.hidden = a.lstm_hidden;
  lo.epochs = a.lstm_epochs;
  DqlOptions dqo;
  dqo.seed = a.seed;
  dqo.iterations = a.dql_iterations;
  nlohmann::json report;
  std::vector<std::vector<float>> weights;
  std::optional<Pca> pca;
  std::map<std::string, LearnedPolicy> policies;
  for (int iter = 1; iter <= 3; ++iter) {
    auto ti = std::chrono::steady_clock::now();
    ObservationFit fit = FitObservation(*ds, *feats, pca ? &*pca : nullptr, weights, fo);
    pca = fit.classifier.pca;
    Log(absl::StrFormat(
        "i%d observation: out-of-fold accuracy %.3f, test accuracy %.3f, temperature %.3f "
        "(OOF NLL %.3f -> %.3f) (%.1fs)",
        iter, fit.oof_accuracy, fit.test_accuracy, fit.temperature, fit.oof_nll_t1, fit.oof_nll_t,
        Since(ti)));
    ObjectModel model = BuildObjectModel(*ds, fit.train, mo);
    model.name = absl::StrCat(a.name, "-i", iter);
    if (iter == 1) {
      ti = std::chrono::steady_clock::now();
      LearnedPolicy dql;
      dql.kind = LearnedPolicy::Kind::kQNetwork;
      dql.description = "deep Q-learning on naive Bayes beliefs (chapter 4)";
      dql.qnet = std::make_shared<QNetworkWeights>(TrainDql(model, fit.train, dqo, Log));
      policies["dql"] = dql;
      Log(absl::StrFormat("dql trained (%.1fs)", Since(ti)));
    }
    ti = std::chrono::steady_clock::now();
    BtsResult bts = RunBts(model, fit.train, bo, Log);
    Log(absl::StrFormat(
        "i%d bts: h %d, delta %.4f, %d rollouts, %d/%d roots with unequal action "
        "values, mean tree %.1f nodes (max %.0f), %.2f ms/root (%.1fs)",
        iter, bts.height, bts.delta, bts.rollouts.size(), bts.informative_roots, bts.root_q.size(),
        bts.mean_nodes, bts.max_nodes, bts.ms_per_root, Since(ti)));
    ti = std::chrono::steady_clock::now();
    const std::string pname = iter == 1 ? "lstm" : absl::StrCat("lstm-i", iter);
    LearnedPolicy lp;
    lp.kind = LearnedPolicy::Kind::kLstm;
    lp.description = absl::StrCat("LSTM 3x", lo.hidden, " on BTS rollouts, iteration ", iter);
    LstmTrainStats ls;
    lp.lstm = std::make_shared<LstmWeights>(TrainLstmPolicy(
        bts.rollouts, C, static_cast<int>(model.actions.size()), bo.input, lo, Log, &ls));
    policies[pname] = lp;
    Log(absl::StrFormat("%s trained: imitation of BTS's best actions %.3f (%.1fs)", pname,
                        ls.imitation, Since(ti)));
    report[absl::StrCat("i", iter, "_lstm")] = {{"epoch_loss", ls.epoch_loss},
                                                {"imitation_train", ls.imitation}};
    if (iter == 1 && a.validate) {
      // Policy choices are made here, on held-out training tracks (never on test).
      nlohmann::json vj;
      for (auto [kind, kname] : {std::pair{ValidationKind::kGrasps, "grasps"},
                                 std::pair{ValidationKind::kObjects, "objects"}}) {
        ti = std::chrono::steady_clock::now();
        absl::StatusOr<ValidationReport> v = ValidateLstm(model, fit.train, bts.rollouts, bo.input,
                                                          lo, kind, a.max_actions, a.seeds);
        if (!v.ok()) return v.status();
        for (int arm = 0; arm < kNumArms; ++arm) {
          Log(absl::StrFormat(
              "validation (held-out %s, %s arm): lstm - random after 1 / 2 actions %+.1f / %+.1f",
              kname, ArmName(static_cast<Arm>(arm)), 100 * (v->lstm[arm][1] - v->random[arm][1]),
              100 * (v->lstm[arm][2] - v->random[arm][2])));
        }
        Log(absl::StrFormat("validation (held-out %s): imitation train %.3f, held out %.3f (%.1fs)",
                            kname, v->imitation_train, v->imitation_val, Since(ti)));
        vj[kname] = {{"lstm", v->lstm},
                     {"random", v->random},
                     {"imitation_train", v->imitation_train},
                     {"imitation_val", v->imitation_val},
                     {"epoch_loss", v->epoch_loss}};
      }
      report["validation"] = vj;
    }
    if (iter == 1) {
      // Novel objects: the policy learns from 60% of the objects only.
      const std::vector<bool> novel = NovelMask(C, a.seed);
      std::vector<BeliefTrack> seen;
      for (const auto& t : fit.train)
        if (!novel[t.label]) seen.push_back(t);
      BtsResult nb = RunBts(model, seen, bo, {});
      LearnedPolicy np = lp;
      np.description = "LSTM on BTS rollouts of 60% of the objects (novel-object experiment)";
      np.lstm = std::make_shared<LstmWeights>(
          TrainLstmPolicy(nb.rollouts, C, static_cast<int>(model.actions.size()), bo.input, lo));
      policies["lstm-novel60"] = np;
      nlohmann::json nj = nlohmann::json::array();
      for (int c = 0; c < C; ++c)
        if (novel[c]) nj.push_back(ds->labels[c]);
      report["novel_objects"] = nj;
      Log("lstm-novel60 trained");
    }
    report[absl::StrCat("i", iter)] = {
        {"oof_accuracy", fit.oof_accuracy}, {"test_accuracy", fit.test_accuracy},
        {"temperature", fit.temperature},   {"bts_height", bts.height},
        {"bts_delta", bts.delta},           {"bts_mean_nodes", bts.mean_nodes},
        {"bts_max_nodes", bts.max_nodes},   {"bts_ms_per_root", bts.ms_per_root},
        {"rollouts", bts.rollouts.size()}};
    model.learned_policies = policies;
    model.default_policy = pname;
    const fs::path dir = a.out / (iter == 3 ? std::string("model") : absl::StrCat("model-i", iter));
    const std::string card = absl::StrCat(
        "# ", model.name, "\n\nTrained by `rubi-train` on ", a.data.string(), " (seed ", a.seed,
        ").\nObservation model iteration ", iter,
        " (HOG + thumbnail -> PCA -> logistic regression, temperature ", fit.temperature,
        ").\nSingle-view test accuracy ", fit.test_accuracy,
        ".\nPolicies dql and lstm were trained on iteration-1 beliefs; lstm-iK on iteration K.\n");
    absl::Status st = SaveModelDir(model, fit.classifier, dir, card);
    if (!st.ok()) return st;
    Log(absl::StrCat("wrote ", dir.string()));
    // eq. 6.15 weights for the next iteration, relative to their mean, on top of a
    // base weight of 1 so that frames no rollout reaches keep counting.
    weights = bts.image_weight;
    double s = 0, n = 0;
    for (const auto& t : weights)
      for (float w : t)
        if (w > 0) s += w, n += 1;
    const double mean = n > 0 ? s / n : 1;
    for (auto& t : weights)
      for (float& w : t) w = static_cast<float>(1.0 + w / mean);
  }
  report["train_seconds"] = Since(t0);
  std::ofstream(a.out / "train_report.json") << report.dump(2) << "\n";
  Log(absl::StrFormat("train: done in %.1fs", Since(t0)));
  return absl::OkStatus();
}

// Test-frame beliefs through the model directory's image classifier.
absl::StatusOr<std::vector<BeliefTrack>> TestBeliefs(const TrackDataset& ds, const fs::path& dir) {
  absl::StatusOr<std::unique_ptr<ObservationModelRuntime>> rt =
      ObservationModelRuntime::Create(dir);
  if (!rt.ok()) return rt.status();
  std::vector<BeliefTrack> out;
  for (const auto& t : ds.tracks) {
    if (t.split != Split::kTest) continue;
    BeliefTrack bt;
    bt.id = t.id;
    bt.label = t.label;
    bt.arm = t.arm;
    for (const auto& f : t.frames) {
      absl::StatusOr<cv::Mat> img = LoadFrameImage(ds, f);
      if (!img.ok()) return img.status();
      absl::StatusOr<std::vector<float>> b = (*rt)->BeliefFromImage(*img, f.bbox);
      if (!b.ok()) return b.status();
      bt.frames.push_back({f.angle, *b});
    }
    out.push_back(std::move(bt));
  }
  return out;
}

EvalRow Row(std::string name, std::shared_ptr<const ObjectModel> model,
            const std::vector<BeliefTrack>* test, std::string policy,
            BeliefUpdateKind update = BeliefUpdateKind::kNaiveBayes, bool non_repeated = true) {
  EvalRow r;
  r.name = std::move(name);
  r.model = std::move(model);
  r.test = test;
  r.policy = std::move(policy);
  r.update = update;
  r.non_repeated = non_repeated;
  return r;
}

absl::Status RunEval(const Args& a) {
  const auto t0 = std::chrono::steady_clock::now();
  absl::StatusOr<TrackDataset> ds = ReadTrackDataset(a.data, false);
  if (!ds.ok()) return ds.status();
  std::vector<std::shared_ptr<const ObjectModel>> models;
  std::vector<std::vector<BeliefTrack>> tests;
  for (const char* name : {"model-i1", "model-i2", "model"}) {
    auto m = LoadObjectModel(a.out / name);
    if (!m.ok()) return m.status();
    auto tb = TestBeliefs(*ds, a.out / name);
    if (!tb.ok()) return tb.status();
    models.push_back(*m);
    tests.push_back(*std::move(tb));
  }
  Log(absl::StrFormat("eval: test beliefs from 3 model directories (%.1fs)", Since(t0)));
  std::vector<EvalRow> rows = {
      Row("random", models[0], &tests[0], "random"),
      Row("sequential", models[0], &tests[0], "sequential"),
      Row("infogain", models[0], &tests[0], "infogain"),
      Row("dql", models[0], &tests[0], "dql"),
      Row("lstm", models[0], &tests[0], "lstm"),
      Row("lstm-i2", models[1], &tests[1], "lstm-i2"),
      Row("lstm-i3", models[2], &tests[2], "lstm-i3"),
      Row("random (i3 classifier)", models[2], &tests[2], "random"),
      Row("random NB revisits", models[0], &tests[0], "random", BeliefUpdateKind::kNaiveBayes,
          false),
      Row("random DR (Dirichlet, revisits)", models[0], &tests[0], "random",
          BeliefUpdateKind::kDirichlet, false),
      Row("random DN (Dirichlet, non-repeated)", models[0], &tests[0], "random",
          BeliefUpdateKind::kDirichlet, true),
  };
  std::vector<EvalResult> results;
  for (int arm = 0; arm < kNumArms; ++arm) {
    for (const auto& r : rows) {
      auto res = Evaluate(r, static_cast<Arm>(arm), a.max_actions, a.seeds);
      if (!res.ok()) return res.status();
      results.push_back(*res);
    }
    Log(absl::StrFormat("eval: %s arm done (%.1fs)", ArmName(static_cast<Arm>(arm)), Since(t0)));
  }
  // Novel objects (policy trained on the other 60%).
  const std::vector<bool> novel = NovelMask(static_cast<int>(ds->labels.size()), a.seed);
  std::vector<EvalResult> novel_res;
  for (int arm = 0; arm < kNumArms; ++arm) {
    for (auto [n, p] : {std::pair{"random (novel objects)", "random"},
                        {"lstm-novel60 (novel objects)", "lstm-novel60"},
                        {"lstm, all objects (novel objects)", "lstm"}}) {
      EvalRow r = Row(n, models[0], &tests[0], p);
      r.object_mask = novel;
      auto res = Evaluate(r, static_cast<Arm>(arm), a.max_actions, a.seeds);
      if (!res.ok()) return res.status();
      novel_res.push_back(*res);
    }
  }
  const std::string md = ResultsMarkdown(results), nmd = ResultsMarkdown(novel_res);
  std::printf("%s\nNovel objects:\n%s\n", md.c_str(), nmd.c_str());
  const fs::path dst = a.docs.empty() ? a.out : a.docs;
  fs::create_directories(dst);
  std::ofstream(a.out / "results.md") << md << "\n### Novel objects\n" << nmd;
  std::vector<EvalResult> all = results;
  all.insert(all.end(), novel_res.begin(), novel_res.end());
  absl::Status st = WriteResultsCsv(all, a.out / "results.csv");
  if (!st.ok()) return st;
  std::vector<EvalResult> main_rows;
  for (const auto& r : results)
    if (r.name.find("random ") != 0 || r.name == "random (i3 classifier)") main_rows.push_back(r);
  for (int arm = 0; arm < kNumArms; ++arm) {
    st = WriteResultsPlot(
        main_rows, arm,
        absl::StrCat("COIL-20 GERMS-like benchmark, ", ArmName(static_cast<Arm>(arm)),
                     " arm: accuracy vs actions"),
        dst / absl::StrCat("aor-accuracy-", ArmName(static_cast<Arm>(arm)), ".png"));
    if (!st.ok()) return st;
  }
  Log(absl::StrFormat("eval: wrote results.md, results.csv and plots in %.1fs", Since(t0)));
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
  for (auto* sc : {train, all}) {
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
                 "skip the validation-split LSTM (held-out training grasps)");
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
  } else if (*proc) {
    st = RunProcedural(a);
  } else if (*germs) {
    st = RunGerms(a);
  } else {
    if (all_data->count() == 0) {
      a.data = a.out / "dataset";
      st = RunCoil(a, a.data);
    }
    if (st.ok()) st = RunTrain(a);
    if (st.ok()) st = RunEval(a);
    if (st.ok()) Log(absl::StrFormat("all: total %.1fs", Since(t0)));
  }
  return st.ok() ? 0 : Fail(st);
}
