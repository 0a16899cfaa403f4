// rubi-train train and eval (docs/aor-learning.md sections 5 and 6).
#include <cmath>
#include <fstream>
#include <map>
#include <optional>
#include <random>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "models/aor_learn/guided.h"
#include "models/aor_learn/pipeline.h"
#include "models/aor_learn/train_cli.h"
#include "models/aor_learn/validation.h"
#include "nlohmann/json.hpp"
#include "spdlog/spdlog.h"

namespace rubi::aor::learn::cli {

void Log(const std::string& s) { spdlog::info("{}", s); }

double Since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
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

namespace {

// GNFQ and ACG (guided.h) on rollouts of BTS's softmax(Q / temperature) over
// `train`, into `policies` ("gnfq", "acg"); their training facts into
// `report` when not null.
absl::Status TrainGuidedPolicies(const ObjectModel& model, const std::vector<BeliefTrack>& train,
                                 BtsOptions bo, uint64_t seed, double temperature,
                                 std::map<std::string, LearnedPolicy>* policies,
                                 nlohmann::json* report) {
  bo.softmax_temperature = temperature;
  bo.seed = seed + 7;
  const BtsResult guide = RunBts(model, train, bo);
  GuidedOptions go;
  go.seed = seed;
  go.gamma = bo.gamma;
  const int A = static_cast<int>(model.actions.size());
  for (const char* gname : {"gnfq", "acg"}) {
    GuidedStats gs;
    const bool q = std::string(gname) == "gnfq";
    absl::StatusOr<QNetworkWeights> gw =
        q ? TrainGnfq(guide.rollouts, A, bo.input, go, {}, &gs)
          : TrainGuidedActorCritic(guide.rollouts, A, bo.input, go, {}, &gs);
    if (!gw.ok()) return gw.status();
    LearnedPolicy gp;
    gp.kind = LearnedPolicy::Kind::kQNetwork;
    gp.description = absl::StrCat(
        q ? "guided NFQ: n-step Q-learning, eq. 6.12 weights (6.5.2)"
          : "guided actor-critic: eq. 6.13-6.14, eq. 6.12 weights (6.5.3); served as the actor's "
            "logits",
        "; rollouts of BTS softmax(Q / ", temperature, ")");
    gp.qnet = std::make_shared<QNetworkWeights>(*std::move(gw));
    (*policies)[gname] = gp;
    if (report != nullptr) {
      (*report)[gname] = {{"epoch_loss", gs.epoch_loss},
                          {"ess_share", gs.ess_share},
                          {"guide_temperature", temperature},
                          {"rollouts", guide.rollouts.size()}};
    }
  }
  return absl::OkStatus();
}

// The BTS-trained policies on the 10 relative offsets, into
// rel.learned_policies ("lstm", "gnfq", "acg"): BTS with Theorem 1's h capped
// at a.relative_bts_height (10 offsets branch twice as wide as the 5
// positions, and a tree of height h holds ~10^h leaves per pooled belief);
// with a.relative_bts_probe, first the time of that BTS on every 48th root at
// horizons 1..5.
absl::Status RunRelativeBts(const Args& a, ObjectModel& rel, const std::vector<BeliefTrack>& train,
                            const BtsOptions& bo, const LstmOptions& lo, nlohmann::json* report) {
  const int C = rel.num_labels(), A = static_cast<int>(rel.actions.size());
  nlohmann::json rj;
  size_t frames = 0;  // every training frame is a root
  for (const auto& t : train) frames += t.frames.size();
  if (a.relative_bts_probe) {
    nlohmann::json pj = nlohmann::json::array();
    for (int h = 1; h <= 5; ++h) {
      BtsOptions po = bo;
      po.max_height = h;
      po.root_stride = 48;
      const auto tp = std::chrono::steady_clock::now();
      const BtsResult pr = RunBts(rel, train, po);
      const double per_tree = pr.ms_per_root / std::max(1, po.pool_nearest);
      Log(absl::StrFormat(
          "relative bts probe: horizon %d, %d roots x %d pooled trees: %.2f ms per root (%.3f ms "
          "per tree), mean %.0f nodes per root (max %.0f); all %d roots would take %.0f s (%.1fs)",
          h, pr.roots, po.pool_nearest, pr.ms_per_root, per_tree, pr.mean_nodes, pr.max_nodes,
          frames, pr.ms_per_root * frames / 1000, Since(tp)));
      pj.push_back({{"horizon", h},
                    {"roots", pr.roots},
                    {"ms_per_root", pr.ms_per_root},
                    {"ms_per_tree", per_tree},
                    {"mean_nodes", pr.mean_nodes},
                    {"max_nodes", pr.max_nodes}});
    }
    rj["probe"] = pj;
  }
  BtsOptions rbo = bo;
  rbo.max_height = a.relative_bts_height;
  auto ti = std::chrono::steady_clock::now();
  const BtsResult rb = RunBts(rel, train, rbo);
  Log(absl::StrFormat(
      "relative bts: horizon %d, %d rollouts, %d/%d roots with unequal action values, mean tree "
      "%.1f nodes (max %.0f), %.2f ms/root (%.1fs)",
      rb.height, rb.rollouts.size(), rb.informative_roots, rb.root_q.size(), rb.mean_nodes,
      rb.max_nodes, rb.ms_per_root, Since(ti)));
  ti = std::chrono::steady_clock::now();
  LearnedPolicy lp;
  lp.kind = LearnedPolicy::Kind::kLstm;
  lp.description = absl::StrCat("LSTM 3x", lo.hidden, " on BTS rollouts (horizon ", rb.height,
                                "), 10 relative offsets");
  LstmTrainStats ls;
  lp.lstm =
      std::make_shared<LstmWeights>(TrainLstmPolicy(rb.rollouts, C, A, rbo.input, lo, Log, &ls));
  rel.learned_policies["lstm"] = lp;
  Log(absl::StrFormat(
      "lstm (relative actions) trained: imitation of BTS's best actions %.3f (%.1fs)", ls.imitation,
      Since(ti)));
  ti = std::chrono::steady_clock::now();
  absl::Status gst =
      TrainGuidedPolicies(rel, train, rbo, a.seed, a.guide_temperature, &rel.learned_policies, &rj);
  if (!gst.ok()) return gst;
  Log(absl::StrFormat("gnfq and acg (relative actions) trained, guide temperature %.1f (%.1fs)",
                      a.guide_temperature, Since(ti)));
  rj["height"] = rb.height;
  rj["mean_nodes"] = rb.mean_nodes;
  rj["max_nodes"] = rb.max_nodes;
  rj["ms_per_root"] = rb.ms_per_root;
  rj["rollouts"] = rb.rollouts.size();
  rj["informative_roots"] = rb.informative_roots;
  rj["lstm_imitation_train"] = ls.imitation;
  (*report)["relative_bts"] = rj;
  return absl::OkStatus();
}

// The horizon of relative-action BTS on held-out grasps (never the test set):
// for H = 1..4, BTS on the relative model, an LSTM on the rollouts whose roots
// are not held out, and it and random through Episode on the held-out tracks.
// Logged and into (*vj)["relative_bts_height"]; the criterion is the sum over
// both arms and actions 1..max_actions of lstm minus random.
absl::Status ValidateRelativeHeights(const Args& a, const ObjectModel& rel,
                                     const std::vector<BeliefTrack>& train, const BtsOptions& bo,
                                     const LstmOptions& lo, nlohmann::json* vj) {
  nlohmann::json hj;
  for (int h = 1; h <= 4; ++h) {
    const auto th = std::chrono::steady_clock::now();
    BtsOptions rbo = bo;
    rbo.max_height = h;
    const BtsResult rb = RunBts(rel, train, rbo);
    absl::StatusOr<ValidationReport> v =
        ValidateLstm(rel, train, rb.rollouts, rbo.input, lo, ValidationKind::kGrasps, a.max_actions,
                     a.seeds, rbo);
    if (!v.ok()) return v.status();
    double sum = 0;
    std::string line;
    for (int arm = 0; arm < kNumArms; ++arm) {
      absl::StrAppend(&line, " ", ArmName(static_cast<Arm>(arm)));
      for (int n = 1; n <= a.max_actions; ++n) {
        const double d = 100 * (v->lstm[arm][n] - v->random[arm][n]);
        sum += d;
        absl::StrAppend(&line, absl::StrFormat(" %+.1f", d));
      }
      absl::StrAppend(&line, ";");
    }
    Log(absl::StrFormat(
        "validation (held-out grasps), relative bts horizon %d: lstm minus random after 1..%d "
        "actions:%s sum %+.1f; bts %.2f ms/root (%.1fs)",
        h, a.max_actions, line, sum, rb.ms_per_root, Since(th)));
    hj[absl::StrCat("h", h)] = {{"lstm", v->lstm},
                                {"random", v->random},
                                {"sum_minus_random", sum},
                                {"ms_per_root", rb.ms_per_root},
                                {"imitation_val", v->imitation_val}};
  }
  (*vj)["relative_bts_height"] = hj;
  return absl::OkStatus();
}

}  // namespace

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
  bo.softmax_temperature = a.bts_temperature;
  bo.pool_nearest = a.pool_nearest;
  bo.max_neighbours = std::max(bo.max_neighbours, a.pool_nearest);
  bo.pool_same_angle = a.pool_same_angle;
  bo.replan = a.bts_replan;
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
  std::vector<BeliefTrack> prev_train;  // the previous iteration's out-of-fold beliefs
  std::map<std::string, LearnedPolicy> policies;
  for (int iter = 1; iter <= 3; ++iter) {
    auto ti = std::chrono::steady_clock::now();
    ObservationFit fit = FitObservation(*ds, *feats, pca ? &*pca : nullptr, weights, fo);
    pca = fit.classifier.pca;
    if (!weights.empty()) {
      // What eq. 6.15 retraining optimises: accuracy under its weights, of the
      // previous and of this iteration's out-of-fold beliefs.
      auto weighted = [&](const std::vector<BeliefTrack>& tr) {
        double hit = 0, n = 0;
        for (size_t t = 0; t < tr.size(); ++t)
          for (size_t f = 0; f < tr[t].frames.size(); ++f) {
            const auto& b = tr[t].frames[f].belief;
            hit +=
                weights[t][f] * (std::max_element(b.begin(), b.end()) - b.begin() == tr[t].label);
            n += weights[t][f];
          }
        return n > 0 ? hit / n : 0.0;
      };
      const double before = weighted(prev_train), after = weighted(fit.train);
      report[absl::StrCat("i", iter, "_eq615_weighted_oof_accuracy_before_after")] = {before,
                                                                                      after};
      Log(absl::StrFormat("i%d eq. 6.15: out-of-fold accuracy under the weights %.4f (i%d) -> %.4f",
                          iter, before, iter - 1, after));
    }
    prev_train = fit.train;
    Log(absl::StrFormat(
        "i%d observation: out-of-fold accuracy %.3f, test accuracy %.3f, temperature %.3f "
        "(OOF NLL %.3f -> %.3f) (%.1fs)",
        iter, fit.oof_accuracy, fit.test_accuracy, fit.temperature, fit.oof_nll_t1, fit.oof_nll_t,
        Since(ti)));
    ObjectModel model = BuildObjectModel(*ds, fit.train, mo);
    model.name = absl::StrCat(a.name, "-i", iter);
    if (iter == 1 && !a.validate_only) {
      ti = std::chrono::steady_clock::now();
      LearnedPolicy dql;
      dql.kind = LearnedPolicy::Kind::kQNetwork;
      dql.description = "deep Q-learning on naive Bayes beliefs (chapter 4)";
      dql.qnet = std::make_shared<QNetworkWeights>(TrainDql(model, fit.train, dqo, Log));
      policies["dql"] = dql;
      Log(absl::StrFormat("dql trained (%.1fs)", Since(ti)));
      // Chapters 4-5's 10 relative offsets: the same classifier and beliefs,
      // DQL, and (RunRelativeBts) the BTS-trained lstm, gnfq and acg on a
      // depth-limited tree (--relative-bts-height, chosen on held-out grasps).
      ti = std::chrono::steady_clock::now();
      ModelBuildOptions mr = mo;
      mr.absolute_actions = false;
      ObjectModel rel = BuildObjectModel(*ds, fit.train, mr);
      rel.name = absl::StrCat(a.name, "-i1-relative");
      LearnedPolicy rdql = dql;
      rdql.description = "deep Q-learning on naive Bayes beliefs, 10 relative offsets (chapter 4)";
      rdql.qnet = std::make_shared<QNetworkWeights>(TrainDql(rel, fit.train, dqo, Log));
      rel.learned_policies["dql"] = rdql;
      rel.default_policy = "dql";
      Log(absl::StrFormat("dql (relative actions) trained (%.1fs)", Since(ti)));
      if (a.relative_bts_height > 0) {
        absl::Status bst = RunRelativeBts(a, rel, fit.train, bo, lo, &report);
        if (!bst.ok()) return bst;
      }
      std::string rel_policies;
      for (const auto& [pn, pol] : rel.learned_policies) absl::StrAppend(&rel_policies, " ", pn);
      ti = std::chrono::steady_clock::now();
      absl::Status rst =
          SaveModelDir(rel, fit.classifier, a.out / "model-i1-relative",
                       absl::StrCat("# ", rel.name,
                                    "\n\nIteration-1 classifier with the 10 relative offsets "
                                    "+-pi/64 ... +-pi/4 (targets clamped to the range); policies",
                                    rel_policies, " (default dql).\n"));
      if (!rst.ok()) return rst;
      Log(absl::StrFormat("relative actions: wrote %s (%.1fs)",
                          (a.out / "model-i1-relative").string(), Since(ti)));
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
                                 std::pair{ValidationKind::kObjects, "objects"},
                                 std::pair{ValidationKind::kAngleBlock, "angle-block"}}) {
        ti = std::chrono::steady_clock::now();
        absl::StatusOr<ValidationReport> v = ValidateLstm(model, fit.train, bts.rollouts, bo.input,
                                                          lo, kind, a.max_actions, a.seeds, bo);
        if (!v.ok()) return v.status();
        for (int arm = 0; arm < kNumArms; ++arm) {
          auto d = [&](const std::vector<std::vector<double>>& x, int n) {
            return 100 * (x[arm][n] - v->random[arm][n]);
          };
          Log(absl::StrFormat(
              "validation (held-out %s, %s arm), minus random after 1 / 2 actions: lstm %+.1f / "
              "%+.1f, sequential %+.1f / %+.1f, infogain %+.1f / %+.1f",
              kname, ArmName(static_cast<Arm>(arm)), d(v->lstm, 1), d(v->lstm, 2),
              d(v->sequential, 1), d(v->sequential, 2), d(v->infogain, 1), d(v->infogain, 2)));
        }
        Log(absl::StrFormat("validation (held-out %s): imitation train %.3f, held out %.3f (%.1fs)",
                            kname, v->imitation_train, v->imitation_val, Since(ti)));
        vj[kname] = {{"lstm", v->lstm},
                     {"random", v->random},
                     {"sequential", v->sequential},
                     {"infogain", v->infogain},
                     {"imitation_train", v->imitation_train},
                     {"imitation_val", v->imitation_val},
                     {"epoch_loss", v->epoch_loss}};
      }
      if (a.relative_bts_height > 0) {  // 0: no relative BTS, so no horizon to choose
        // --relative-bts-height's default was chosen here (docs/aor-results.md).
        ModelBuildOptions mr = mo;
        mr.absolute_actions = false;
        const ObjectModel relv = BuildObjectModel(*ds, fit.train, mr);
        absl::Status hst = ValidateRelativeHeights(a, relv, fit.train, bo, lo, &vj);
        if (!hst.ok()) return hst;
      }
      report["validation"] = vj;
      if (a.validate_only) {
        std::ofstream(a.out / "train_report.json") << report.dump(2) << "\n";
        Log(absl::StrFormat("train: --validate-only, stopped after validation (%.1fs)", Since(t0)));
        return absl::OkStatus();
      }
    }
    if (iter == 1) {
      // Chapter 6's guided baselines (guided.h). Their guide is BTS's softmax
      // at --guide-temperature: the LSTM's rollouts (T 0.3) almost never try
      // the actions BTS ranks low, so a learner of returns has no data on
      // them. The temperature is chosen on held-out grasps (below, logged).
      if (a.validate) {
        const std::vector<bool> val =
            ValidationSplit(fit.train, C, ValidationKind::kGrasps, a.seed);
        std::vector<BeliefTrack> trn, vt;
        for (size_t t = 0; t < fit.train.size(); ++t) (val[t] ? vt : trn).push_back(fit.train[t]);
        nlohmann::json gj;
        for (double temp : {0.3, 1.0, 3.0, 10.0}) {
          ti = std::chrono::steady_clock::now();
          ObjectModel vm = model;
          vm.learned_policies.clear();
          absl::Status gst =
              TrainGuidedPolicies(vm, trn, bo, a.seed, temp, &vm.learned_policies, nullptr);
          if (!gst.ok()) return gst;
          auto shared = std::make_shared<const ObjectModel>(vm);
          std::string line;
          for (const char* p : {"random", "gnfq", "acg"}) {
            for (int arm = 0; arm < kNumArms; ++arm) {
              auto r =
                  Evaluate(Row(p, shared, &vt, p), static_cast<Arm>(arm), a.max_actions, a.seeds);
              if (!r.ok()) return r.status();
              gj[absl::StrCat("T", temp)][p][ArmName(static_cast<Arm>(arm))] = r->mean;
              absl::StrAppend(
                  &line, absl::StrFormat(" %s %s %.3f / %.3f;", p, ArmName(static_cast<Arm>(arm)),
                                         r->mean[1], r->mean[2]));
            }
          }
          Log(
              absl::StrFormat("validation (held-out grasps), guide temperature %.1f, after 1 / 2 "
                              "actions:%s (%.1fs)",
                              temp, line, Since(ti)));
        }
        report["validation_guided"] = gj;
      }
      ti = std::chrono::steady_clock::now();
      absl::Status gst = TrainGuidedPolicies(model, fit.train, bo, a.seed, a.guide_temperature,
                                             &policies, &report);
      if (!gst.ok()) return gst;
      Log(absl::StrFormat("gnfq and acg trained, guide temperature %.1f (%.1fs)",
                          a.guide_temperature, Since(ti)));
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
        {"rollouts", bts.rollouts.size()},  {"bts_replan", bo.replan}};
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
    {
      // Where eq. 6.15 puts the weight: share per absolute action position
      // (the frame nearest each position), next to the uniform share.
      std::vector<double> share(model.actions.size(), 0.0);
      double total = 0;
      for (size_t t = 0; t < fit.train.size(); ++t) {
        for (size_t f = 0; f < fit.train[t].frames.size(); ++f) {
          const double ang = fit.train[t].frames[f].angle;
          size_t best = 0;
          for (size_t k = 1; k < model.actions.size(); ++k)
            if (std::abs(model.actions.values[k] - ang) <
                std::abs(model.actions.values[best] - ang))
              best = k;
          share[best] += weights[t][f];
          total += weights[t][f];
        }
      }
      for (double& x : share) x = total > 0 ? x / total : 0;
      report[absl::StrCat("i", iter, "_eq615_weight_share_by_position")] = share;
      // ... and on the frames the classifier already gets right vs the others.
      double wr = 0, nr = 0, ww = 0, nw = 0;
      for (size_t t = 0; t < fit.train.size(); ++t) {
        for (size_t f = 0; f < fit.train[t].frames.size(); ++f) {
          const auto& b = fit.train[t].frames[f].belief;
          const bool right = std::max_element(b.begin(), b.end()) - b.begin() == fit.train[t].label;
          (right ? wr : ww) += weights[t][f];
          (right ? nr : nw) += 1;
        }
      }
      const double mr = nr > 0 ? wr / nr : 0, mw = nw > 0 ? ww / nw : 0;
      report[absl::StrCat("i", iter, "_eq615_mean_weight_oof_right_wrong")] = {mr, mw};
      Log(absl::StrFormat(
          "i%d eq. 6.15 weights: share by position %.3f %.3f %.3f %.3f %.3f; mean on frames the "
          "classifier gets right %.4f, wrong %.4f (ratio %.2f)",
          iter, share[0], share.size() > 1 ? share[1] : 0.0, share.size() > 2 ? share[2] : 0.0,
          share.size() > 3 ? share[3] : 0.0, share.size() > 4 ? share[4] : 0.0, mr, mw,
          mw > 0 ? mr / mw : 0.0));
    }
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

namespace {

// model with its Dirichlet refitted on `tracks`: one Dirichlet per (object,
// slot) as BuildObjectModel does, or (pooled) one per object shared by every
// slot, fitted on all the object's frames.
ObjectModel RefitDirichlet(const ObjectModel& base, const TrackDataset& ds,
                           const std::vector<BeliefTrack>& tracks, bool pooled) {
  ObjectModel m = base;
  m.learned_policies.clear();
  if (!pooled) {
    m.dirichlet = BuildObjectModel(ds, tracks, ModelBuildOptions{}).dirichlet;
    return m;
  }
  const int C = m.num_labels();
  DirichletParams d;
  d.num_slots = static_cast<int>(m.actions.size()) + 1;
  d.num_labels = C;
  std::vector<std::vector<double>> per_object;
  for (int obj = 0; obj < C; ++obj) {
    std::vector<std::vector<float>> bs;
    for (const auto& t : tracks)
      if (t.label == obj)
        for (const auto& f : t.frames) bs.push_back(f.belief);
    per_object.push_back(FitDirichlet(bs, std::vector<double>(C, 1.0), 150));
  }
  for (int s = 0; s < d.num_slots; ++s)
    for (int obj = 0; obj < C; ++obj)
      d.alpha.insert(d.alpha.end(), per_object[obj].begin(), per_object[obj].end());
  d.ComputeNormalisers();
  m.dirichlet = std::move(d);
  return m;
}

// Single-view accuracy of belief tracks per nearest absolute position.
std::vector<double> AccuracyByPosition(const std::vector<BeliefTrack>& tracks,
                                       const ActionSet& positions) {
  std::vector<double> hit(positions.size(), 0.0), n(positions.size(), 0.0);
  for (const auto& t : tracks) {
    for (const auto& f : t.frames) {
      size_t best = 0;
      for (size_t k = 1; k < positions.size(); ++k)
        if (std::abs(positions.values[k] - f.angle) < std::abs(positions.values[best] - f.angle))
          best = k;
      const int p =
          static_cast<int>(std::max_element(f.belief.begin(), f.belief.end()) - f.belief.begin());
      hit[best] += p == t.label;
      n[best] += 1;
    }
  }
  for (size_t k = 0; k < hit.size(); ++k) hit[k] = n[k] > 0 ? hit[k] / n[k] : 0;
  return hit;
}

}  // namespace

absl::Status RunEval(const Args& a, EvalTables* out) {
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
  // Rows of the main table; a new learned policy of model-i1 is one more line.
  auto static_row = [](std::string name, std::shared_ptr<const ObjectModel> m,
                       const std::vector<BeliefTrack>* t) {
    EvalRow r =
        Row(std::move(name), std::move(m), t, "random", BeliefUpdateKind::kNaiveBayes, false);
    r.random_views = true;
    return r;
  };
  std::vector<EvalRow> rows = {
      Row("random", models[0], &tests[0], "random"),
      static_row("static OR (random views, NB)", models[0], &tests[0]),
      Row("sequential", models[0], &tests[0], "sequential"),
      Row("infogain", models[0], &tests[0], "infogain"),
      Row("dql", models[0], &tests[0], "dql"),
      Row("gnfq", models[0], &tests[0], "gnfq"),
      Row("acg", models[0], &tests[0], "acg"),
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
  // Pure BTS (upper reference) plans over the training beliefs: the
  // iteration-1 out-of-fold beliefs, recomputed here (deterministic, as in train).
  absl::StatusOr<std::vector<Eigen::MatrixXf>> feats = ComputeFeatures(*ds);
  if (!feats.ok()) return feats.status();
  const ObservationFit fit1 = FitObservation(*ds, *feats, nullptr, {}, ObservationFitOptions{});
  BtsOptions bo;
  bo.pool_nearest = a.pool_nearest;
  std::vector<EvalResult> results;
  for (int arm = 0; arm < kNumArms; ++arm) {
    for (const auto& r : rows) {
      auto res = Evaluate(r, static_cast<Arm>(arm), a.max_actions, a.seeds);
      if (!res.ok()) return res.status();
      results.push_back(*res);
    }
    const auto tb = std::chrono::steady_clock::now();
    auto bres = EvaluateOnlineBts("bts online (reference)", *models[0], fit1.train, tests[0],
                                  static_cast<Arm>(arm), a.max_actions, bo);
    if (!bres.ok()) return bres.status();
    results.push_back(*bres);
    Log(absl::StrFormat("eval: online BTS, %s arm, %d starts, %.2f ms per start (%.1fs)",
                        ArmName(static_cast<Arm>(arm)), bres->starts,
                        1000 * Since(tb) / std::max(1, bres->starts), Since(tb)));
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
  // The 10 relative offsets (model-i1-relative, same classifier as model-i1):
  // the BTS-trained learners (lstm, gnfq, acg) where train ran relative BTS
  // (--relative-bts-height > 0).
  std::vector<EvalResult> rel_res, steps_res;
  auto rel = LoadObjectModel(a.out / "model-i1-relative");
  if (!rel.ok()) return rel.status();
  std::vector<EvalRow> rel_rows = {
      Row("random (relative)", *rel, &tests[0], "random"),
      static_row("static OR (random views, NB)", *rel, &tests[0]),
      Row("sequential (relative)", *rel, &tests[0], "sequential"),
      Row("infogain (relative)", *rel, &tests[0], "infogain"),
      Row("dql (relative)", *rel, &tests[0], "dql"),
  };
  for (const char* p : {"gnfq", "acg", "lstm"}) {
    if ((*rel)->learned_policies.count(p) > 0) {
      rel_rows.push_back(Row(absl::StrCat(p, " (relative)"), *rel, &tests[0], p));
    }
  }
  // Table 4.2 (below): every naive-Bayes row so far.
  const size_t num_steps_rows = rel_rows.size();
  rel_rows.push_back(Row("random DR (relative, revisits)", *rel, &tests[0], "random",
                         BeliefUpdateKind::kDirichlet, false));
  rel_rows.push_back(Row("random DN (relative, non-repeated)", *rel, &tests[0], "random",
                         BeliefUpdateKind::kDirichlet, true));
  const int kSteps = kStepsActions;
  for (int arm = 0; arm < kNumArms; ++arm) {
    for (const auto& r : rel_rows) {
      auto res = Evaluate(r, static_cast<Arm>(arm), a.max_actions, a.seeds);
      if (!res.ok()) return res.status();
      rel_res.push_back(*res);
    }
    // Table 4.2: up to 30 actions, GERMS-style (revisits allowed).
    for (size_t i = 0; i < num_steps_rows; ++i) {
      EvalRow r = rel_rows[i];
      r.non_repeated = false;
      if (!r.random_views) r.name = absl::StrCat(r.name, ", revisits");
      auto res = Evaluate(r, static_cast<Arm>(arm), kSteps, a.seeds);
      if (!res.ok()) return res.status();
      steps_res.push_back(*res);
    }
  }
  Log(absl::StrFormat("eval: relative actions and %d-step table done (%.1fs)", kSteps, Since(t0)));
  // The disagreements with the thesis (docs/aor-results.md): experiments that
  // depend on the observation model only, so on the first training seed.
  std::string ablation_md;
  std::vector<EvalResult> dir_res;
  if (a.ablations) {
    const ObjectModel pooled = RefitDirichlet(*models[0], *ds, fit1.train, true);
    const ObjectModel oracle = RefitDirichlet(*models[0], *ds, tests[0], false);
    auto pm = std::make_shared<const ObjectModel>(pooled);
    auto om = std::make_shared<const ObjectModel>(oracle);
    std::vector<EvalRow> dr = {
        Row("NB, test", models[0], &tests[0], "random", BeliefUpdateKind::kNaiveBayes, true),
        Row("DN, test", models[0], &tests[0], "random", BeliefUpdateKind::kDirichlet, true),
        Row("NB, training tracks (out-of-fold)", models[0], &fit1.train, "random",
            BeliefUpdateKind::kNaiveBayes, true),
        Row("DN, training tracks (the beliefs alpha was fitted on)", models[0], &fit1.train,
            "random", BeliefUpdateKind::kDirichlet, true),
        Row("DN, one Dirichlet per object (slots pooled), test", pm, &tests[0], "random",
            BeliefUpdateKind::kDirichlet, true),
        Row("DN, alpha fitted on the test beliefs (oracle), test", om, &tests[0], "random",
            BeliefUpdateKind::kDirichlet, true),
    };
    for (int arm = 0; arm < kNumArms; ++arm) {
      for (const auto& r : dr) {
        auto res = Evaluate(r, static_cast<Arm>(arm), a.max_actions, a.seeds);
        if (!res.ok()) return res.status();
        dir_res.push_back(*res);
      }
    }
    absl::StrAppend(&ablation_md, "\n### Dirichlet vs naive Bayes (random policy, non-repeated)\n",
                    ResultsMarkdown(dir_res));
    // eq. 6.15: where single-view accuracy moves, per wrist position.
    absl::StrAppend(&ablation_md,
                    "\n### Single-view accuracy by wrist position (test frames, both arms)\n\n| "
                    "classifier |");
    for (double v : models[0]->actions.values)
      absl::StrAppend(&ablation_md, absl::StrFormat(" %.2f |", v));
    absl::StrAppend(&ablation_md, " all |\n|---|");
    for (size_t k = 0; k <= models[0]->actions.size(); ++k) absl::StrAppend(&ablation_md, "---|");
    absl::StrAppend(&ablation_md, "\n");
    for (int i = 0; i < 4; ++i) {
      // i == 3: the training tracks' out-of-fold beliefs, what BTS plans with.
      const std::vector<BeliefTrack>& tr = i < 3 ? tests[i] : fit1.train;
      const std::vector<double> acc = AccuracyByPosition(tr, models[0]->actions);
      double hit = 0, n = 0;
      for (const auto& t : tr)
        for (const auto& f : t.frames) {
          hit += std::max_element(f.belief.begin(), f.belief.end()) - f.belief.begin() == t.label;
          n += 1;
        }
      absl::StrAppend(&ablation_md, i < 3 ? absl::StrCat("| i", i + 1, " |")
                                          : std::string("| i1, training tracks out-of-fold |"));
      for (double x : acc) absl::StrAppend(&ablation_md, absl::StrFormat(" %.3f |", x));
      absl::StrAppend(&ablation_md, absl::StrFormat(" %.3f |\n", n > 0 ? hit / n : 0.0));
    }
    Log(absl::StrFormat("eval: ablations done (%.1fs)", Since(t0)));
  }
  std::vector<EvalResult> set_rows;
  for (const auto& r : results)
    for (const char* n : {"sequential", "infogain", "dql", "gnfq", "acg", "lstm", "lstm-i3",
                          "bts online (reference)"})
      if (r.name == n) set_rows.push_back(r);
  absl::StrAppend(&ablation_md, "\n### Which three positions the first 3 actions visit\n",
                  SetsAfter3Markdown(set_rows, models[0]->actions, 4));
  if (a.ablations) {
    absl::StrAppend(
        &ablation_md, "\n### Fixed 3-position sets (open loop)\n",
        FixedSetsMarkdown(*models[0], tests[0], 3, "test tracks, i1 classifier"),
        FixedSetsMarkdown(*models[0], fit1.train, 3,
                          "training tracks, out-of-fold beliefs (what BTS plans with)"));
  }
  const std::vector<double> levels = {0.65, 0.70, 0.75, 0.80, 0.85, 0.90};
  const std::string md = ResultsMarkdown(results), nmd = ResultsMarkdown(novel_res),
                    rmd = ResultsMarkdown(rel_res),
                    smd = StepsToAccuracyMarkdown(steps_res, levels);
  std::printf(
      "%s\nNovel objects:\n%s\nRelative actions:\n%s\nTable 4.2 (relative, %d steps):\n%s\n",
      md.c_str(), nmd.c_str(), rmd.c_str(), kSteps, smd.c_str());
  const fs::path dst = a.docs.empty() ? a.out : a.docs;
  fs::create_directories(dst);
  const std::string amd = ActionShareMarkdown(results, models[0]->actions, 3);
  std::printf("Where the wrist goes (share of starts per action, first seed):\n%s\n%s\n",
              amd.c_str(), ablation_md.c_str());
  std::ofstream(a.out / "results.md")
      << md << "\n### Novel objects\n"
      << nmd << "\n### Relative actions\n"
      << rmd << "\n### Table 4.2: relative actions, up to " << kSteps << " actions\n"
      << smd << "\n### Where the wrist goes\n"
      << amd << ablation_md;
  std::vector<EvalResult> all = results;
  all.insert(all.end(), novel_res.begin(), novel_res.end());
  all.insert(all.end(), rel_res.begin(), rel_res.end());
  all.insert(all.end(), steps_res.begin(), steps_res.end());
  absl::Status st = WriteResultsCsv(all, a.out / "results.csv");
  if (!st.ok()) return st;
  st = WritePlots(results, rel_res, steps_res, dst);
  if (!st.ok()) return st;
  Log(absl::StrFormat("eval: wrote results.md, results.csv and plots in %.1fs", Since(t0)));
  if (out != nullptr) {
    *out = EvalTables{results, novel_res, rel_res, steps_res,
                      absl::StrCat("\n### Where the wrist goes\n", amd, ablation_md)};
  }
  return absl::OkStatus();
}

absl::Status WritePlots(const std::vector<EvalResult>& results,
                        const std::vector<EvalResult>& rel_res,
                        const std::vector<EvalResult>& steps_res, const fs::path& dst) {
  std::vector<EvalResult> main_rows;
  for (const auto& r : results)
    if (r.name.find("random ") != 0 || r.name == "random (i3 classifier)") main_rows.push_back(r);
  for (int arm = 0; arm < kNumArms; ++arm) {
    const std::string an = ArmName(static_cast<Arm>(arm));
    absl::Status st = WriteResultsPlot(
        main_rows, arm,
        absl::StrCat("COIL-20 GERMS-like benchmark, ", an, " arm: accuracy vs actions"),
        dst / absl::StrCat("aor-accuracy-", an, ".png"));
    if (!st.ok()) return st;
    st = WriteResultsPlot(
        rel_res, arm,
        absl::StrCat("COIL-20, ", an, " arm, 10 relative offsets: accuracy vs actions"),
        dst / absl::StrCat("aor-accuracy-relative-", an, ".png"));
    if (!st.ok()) return st;
    if (steps_res.empty()) continue;
    st = WriteResultsPlot(
        steps_res, arm,
        absl::StrCat("COIL-20, ", an, " arm, relative offsets with revisits, 30 actions"),
        dst / absl::StrCat("aor-steps-relative-", an, ".png"));
    if (!st.ok()) return st;
  }
  return absl::OkStatus();
}

}  // namespace rubi::aor::learn::cli
