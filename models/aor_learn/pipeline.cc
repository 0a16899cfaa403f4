// Features, observation fit, object model and model directories.
#include "models/aor_learn/pipeline.h"

#include <chrono>
#include <cmath>
#include <numbers>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "models/aor/belief.h"

namespace rubi::aor::learn {

absl::StatusOr<std::vector<Eigen::MatrixXf>> ComputeFeatures(const TrackDataset& ds,
                                                             const Progress& progress) {
  std::vector<Eigen::MatrixXf> out;
  const auto start = std::chrono::steady_clock::now();
  for (size_t t = 0; t < ds.tracks.size(); ++t) {
    const ImageTrack& tr = ds.tracks[t];
    Eigen::MatrixXf m;
    for (size_t f = 0; f < tr.frames.size(); ++f) {
      absl::StatusOr<cv::Mat> img = LoadFrameImage(ds, tr.frames[f]);
      if (!img.ok()) return img.status();
      absl::StatusOr<Eigen::VectorXf> x = ImageFeatures(*img, tr.frames[f].bbox);
      if (!x.ok()) {
        return absl::Status(x.status().code(), absl::StrCat(ds.ImagePath(tr.frames[f]).string(),
                                                            ": ", x.status().message()));
      }
      if (f == 0) m.resize(tr.frames.size(), x->size());
      m.row(f) = x->transpose();
    }
    out.push_back(std::move(m));
    if (progress && ((t + 1) % 40 == 0 || t + 1 == ds.tracks.size())) {
      const double el =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      const double done = (t + 1.0) / ds.tracks.size();
      progress(absl::StrFormat("features: %d/%d tracks, elapsed %.1fs ETA %.1fs", t + 1,
                               ds.tracks.size(), el, el * (1 - done) / done));
    }
  }
  return out;
}

namespace {

std::vector<BeliefTrack> ToBeliefTracks(const TrackDataset& ds, const std::vector<size_t>& index,
                                        const std::vector<Eigen::MatrixXf>& beliefs) {
  std::vector<BeliefTrack> out;
  for (size_t k = 0; k < index.size(); ++k) {
    const ImageTrack& tr = ds.tracks[index[k]];
    BeliefTrack bt;
    bt.id = tr.id;
    bt.label = tr.label;
    bt.arm = tr.arm;
    for (size_t f = 0; f < tr.frames.size(); ++f) {
      BeliefFrame bf;
      bf.angle = tr.frames[f].angle;
      bf.belief.assign(beliefs[k].cols(), 0.0f);
      for (int c = 0; c < beliefs[k].cols(); ++c) bf.belief[c] = beliefs[k](f, c);
      bt.frames.push_back(std::move(bf));
    }
    out.push_back(std::move(bt));
  }
  return out;
}

double Accuracy(const std::vector<BeliefTrack>& tracks) {
  double ok = 0, n = 0;
  for (const auto& t : tracks) {
    for (const auto& f : t.frames) {
      ok += std::max_element(f.belief.begin(), f.belief.end()) - f.belief.begin() == t.label;
      n += 1;
    }
  }
  return n > 0 ? ok / n : 0;
}

}  // namespace

ObservationFit FitObservation(const TrackDataset& ds, const std::vector<Eigen::MatrixXf>& feats,
                              const Pca* pca_in, const std::vector<std::vector<float>>& weights,
                              const ObservationFitOptions& o) {
  ObservationFit fit;
  const int C = static_cast<int>(ds.labels.size());
  // Fold of each training track: its rank among the label's training tracks.
  std::vector<int> fold(ds.tracks.size(), -1), per_label(C, 0);
  for (size_t t = 0; t < ds.tracks.size(); ++t) {
    if (ds.tracks[t].split == Split::kTrain) {
      fold[t] = per_label[ds.tracks[t].label]++ % o.folds;
      fit.train_index.push_back(t);
    } else {
      fit.test_index.push_back(t);
    }
  }
  auto stack = [&](const std::vector<size_t>& idx, int skip_fold, int only_fold) {
    int n = 0;
    for (size_t t : idx) {
      if ((skip_fold >= 0 && fold[t] == skip_fold) || (only_fold >= 0 && fold[t] != only_fold))
        continue;
      n += static_cast<int>(feats[t].rows());
    }
    Eigen::MatrixXf x(n, feats[idx[0]].cols());
    std::vector<int> y;
    std::vector<float> w;
    int r = 0;
    for (size_t k = 0; k < idx.size(); ++k) {
      const size_t t = idx[k];
      if ((skip_fold >= 0 && fold[t] == skip_fold) || (only_fold >= 0 && fold[t] != only_fold))
        continue;
      x.middleRows(r, feats[t].rows()) = feats[t];
      r += static_cast<int>(feats[t].rows());
      for (int f = 0; f < feats[t].rows(); ++f) {
        y.push_back(ds.tracks[t].label);
        w.push_back(weights.empty() ? 1.0f : weights[k][f]);
      }
    }
    return std::make_tuple(x, y, w);
  };
  auto [xall, yall, wall] = stack(fit.train_index, -1, -1);
  fit.classifier.labels = ds.labels;
  fit.classifier.pca = pca_in ? *pca_in : FitPca(xall, o.pca_components);
  const Pca& pca = fit.classifier.pca;
  // Out-of-fold logits for every training frame.
  std::vector<Eigen::MatrixXf> oof_logits(fit.train_index.size());
  for (int k = 0; k < o.folds; ++k) {
    auto [x, y, w] = stack(fit.train_index, k, -1);
    if (x.rows() == 0) continue;
    const LogReg lr = TrainLogReg(pca.Apply(x), y, C, w, o.lr);
    for (size_t i = 0; i < fit.train_index.size(); ++i) {
      if (fold[fit.train_index[i]] == k) oof_logits[i] = lr.Logits(pca.Apply(feats[fit.train_index[i]]));
    }
  }
  Eigen::MatrixXf all_logits(xall.rows(), C);
  {
    int r = 0;
    for (const auto& l : oof_logits) {
      all_logits.middleRows(r, l.rows()) = l;
      r += static_cast<int>(l.rows());
    }
  }
  fit.temperature = FitTemperature(all_logits, yall);
  fit.oof_nll_t1 = MeanNll(all_logits, yall, 1.0);
  fit.oof_nll_t = MeanNll(all_logits, yall, fit.temperature);
  fit.classifier.temperature = fit.temperature;
  fit.classifier.class_mass = Softmax(all_logits, fit.temperature).colwise().sum().transpose();
  fit.classifier.lr = TrainLogReg(pca.Apply(xall), yall, C, wall, o.lr);
  std::vector<Eigen::MatrixXf> train_b, test_b;
  for (const auto& l : oof_logits) {
    train_b.push_back(ClassNormalised(Softmax(l, fit.temperature), fit.classifier.class_mass));
  }
  for (size_t t : fit.test_index) test_b.push_back(fit.classifier.Beliefs(feats[t]));
  fit.train = ToBeliefTracks(ds, fit.train_index, train_b);
  fit.test = ToBeliefTracks(ds, fit.test_index, test_b);
  fit.oof_accuracy = Accuracy(fit.train);
  fit.test_accuracy = Accuracy(fit.test);
  return fit;
}

ActionSet MakeActions(bool absolute) {
  ActionSet a;
  constexpr double pi = std::numbers::pi;
  if (absolute) {
    a.kind = ActionKind::kAbsolute;
    a.values = {0, pi / 4, pi / 2, 3 * pi / 4, pi};
  } else {
    a.kind = ActionKind::kRelative;
    for (double d : {64.0, 32.0, 16.0, 8.0, 4.0}) {
      a.values.push_back(-pi / d);
      a.values.push_back(pi / d);
    }
  }
  return a;
}

ObjectModel BuildObjectModel(const TrackDataset& ds, const std::vector<BeliefTrack>& train,
                             const ModelBuildOptions& o) {
  ObjectModel m;
  m.name = o.name;
  m.description = "active object recognition model trained by rubi-train";
  m.provenance = absl::StrCat("trained by rubi-train on ", ds.dir.string());
  m.labels = ds.labels;
  m.actions = MakeActions(o.absolute_actions);
  m.arm_range = ds.arm_range;
  // Half the typical frame spacing: a target that lands on a visited frame is "visited".
  double spacing = 0;
  int n = 0;
  for (const auto& t : train) {
    if (t.frames.size() > 1) {
      spacing += (t.frames.back().angle - t.frames.front().angle) / (t.frames.size() - 1);
      ++n;
    }
  }
  m.angle_tolerance = n > 0 ? 0.5 * spacing / n : 0.01;
  const int C = m.num_labels();
  for (int arm = 0; arm < kNumArms; ++arm) {
    ObservationModel ob;
    ob.num_bins = o.obs_bins;
    ob.num_labels = C;
    std::vector<double> counts(static_cast<size_t>(o.obs_bins) * C * C, 1.0);  // Laplace
    for (const auto& t : train) {
      if (static_cast<int>(t.arm) != arm) continue;
      for (const auto& f : t.frames) {
        const int bin = ob.BinOf(f.angle, m.arm_range[arm]);
        const int p = static_cast<int>(std::max_element(f.belief.begin(), f.belief.end()) -
                                       f.belief.begin());
        counts[(static_cast<size_t>(bin) * C + t.label) * C + p] += 1;
      }
    }
    for (size_t r = 0; r < counts.size() / C; ++r) {
      double s = 0;
      for (int p = 0; p < C; ++p) s += counts[r * C + p];
      for (int p = 0; p < C; ++p) ob.probs.push_back(static_cast<float>(counts[r * C + p] / s));
    }
    m.observation[arm] = std::move(ob);
  }
  if (o.fit_dirichlet) {
    DirichletParams d;
    d.num_slots = static_cast<int>(m.actions.size()) + 1;
    d.num_labels = C;
    for (int s = 0; s < d.num_slots; ++s) {
      for (int obj = 0; obj < C; ++obj) {
        std::vector<std::vector<float>> bs;
        for (const auto& t : train) {
          if (t.label != obj) continue;
          const AngleRange& range = m.arm_range[static_cast<int>(t.arm)];
          for (size_t f = 0; f < t.frames.size(); f += (s == 0 ? 1 : 3)) {
            const size_t g = s == 0 ? f
                                    : t.NearestFrame(m.actions.TargetAngle(
                                          s - 1, t.frames[f].angle, range));
            bs.push_back(t.frames[g].belief);
          }
        }
        const std::vector<double> alpha = FitDirichlet(bs, std::vector<double>(C, 1.0), 150);
        d.alpha.insert(d.alpha.end(), alpha.begin(), alpha.end());
      }
    }
    d.ComputeNormalisers();
    m.dirichlet = std::move(d);
  }
  return m;
}

absl::Status SaveModelDir(const ObjectModel& model, const ObservationClassifier& classifier,
                          const std::filesystem::path& dir, const std::string& card) {
  namespace fs = std::filesystem;
  const fs::path parent = dir.parent_path().empty() ? fs::path(".") : dir.parent_path();
  const fs::path staging = parent / absl::StrCat(".", dir.filename().string(), ".staging");
  const fs::path old = parent / absl::StrCat(".", dir.filename().string(), ".old");
  std::error_code ec;
  fs::remove_all(staging, ec);
  fs::remove_all(old, ec);
  absl::Status st = SaveObjectModel(model, staging, card);
  if (!st.ok()) return st;
  st = SaveObservationClassifier(classifier, staging);
  if (!st.ok()) {
    fs::remove_all(staging, ec);
    return st;
  }
  const bool had = fs::exists(dir);
  if (had) {
    fs::rename(dir, old, ec);
    if (ec) return absl::InternalError(absl::StrCat("cannot move ", dir.string(), " aside: ", ec.message()));
  }
  fs::rename(staging, dir, ec);
  if (ec) {
    if (had) fs::rename(old, dir, ec);
    return absl::InternalError(absl::StrCat("cannot rename into ", dir.string()));
  }
  fs::remove_all(old, ec);
  return absl::OkStatus();
}

}  // namespace rubi::aor::learn
