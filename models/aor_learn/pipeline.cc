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
  std::vector<int> per_label(C, 0), track_fold(ds.tracks.size(), 0);
  int n = 0;
  for (size_t t = 0; t < ds.tracks.size(); ++t) {
    if (ds.tracks[t].split == Split::kTrain) {
      track_fold[t] = per_label[ds.tracks[t].label]++ % o.folds;
      fit.train_index.push_back(t);
      n += static_cast<int>(feats[t].rows());
    } else {
      fit.test_index.push_back(t);
    }
  }
  // Every training frame as one row, with its fold.
  Eigen::MatrixXf x(n, feats[fit.train_index[0]].cols());
  std::vector<int> y, fold;
  std::vector<float> w;
  int r = 0;
  for (size_t k = 0; k < fit.train_index.size(); ++k) {
    const size_t t = fit.train_index[k];
    const ImageTrack& tr = ds.tracks[t];
    const AngleRange& range = ds.arm_range[static_cast<int>(tr.arm)];
    x.middleRows(r, feats[t].rows()) = feats[t];
    r += static_cast<int>(feats[t].rows());
    for (int f = 0; f < feats[t].rows(); ++f) {
      y.push_back(tr.label);
      w.push_back(weights.empty() ? 1.0f : weights[k][f]);
      if (o.fold_by_angle) {
        const double u =
            (tr.frames[f].angle - range.min_angle) / (range.max_angle - range.min_angle);
        fold.push_back(std::min(o.folds - 1, static_cast<int>(u * o.folds)));
      } else {
        fold.push_back(track_fold[t]);
      }
    }
  }
  fit.classifier.labels = ds.labels;
  fit.classifier.pca = pca_in ? *pca_in : FitPca(x, o.pca_components);
  const Eigen::MatrixXf z = fit.classifier.pca.Apply(x);
  Eigen::MatrixXf oof(n, C);
  for (int k = 0; k < o.folds; ++k) {
    std::vector<int> in, out;
    for (int i = 0; i < n; ++i) (fold[i] == k ? out : in).push_back(i);
    if (in.empty() || out.empty()) continue;
    Eigen::MatrixXf zi(in.size(), z.cols());
    std::vector<int> yi;
    std::vector<float> wi;
    for (size_t j = 0; j < in.size(); ++j) {
      zi.row(j) = z.row(in[j]);
      yi.push_back(y[in[j]]);
      wi.push_back(w[in[j]]);
    }
    const LogReg lr = TrainLogReg(zi, yi, C, wi, o.lr);
    for (int i : out) oof.row(i) = lr.Logits(z.row(i));
  }
  fit.temperature = FitTemperature(oof, y);
  fit.oof_nll_t1 = MeanNll(oof, y, 1.0);
  fit.oof_nll_t = MeanNll(oof, y, fit.temperature);
  fit.classifier.temperature = fit.temperature;
  fit.classifier.class_mass = Softmax(oof, fit.temperature).colwise().sum().transpose();
  fit.classifier.lr = TrainLogReg(z, y, C, w, o.lr);
  const Eigen::MatrixXf oof_b =
      ClassNormalised(Softmax(oof, fit.temperature), fit.classifier.class_mass);
  std::vector<Eigen::MatrixXf> train_b, test_b;
  r = 0;
  for (size_t t : fit.train_index) {
    train_b.push_back(oof_b.middleRows(r, feats[t].rows()));
    r += static_cast<int>(feats[t].rows());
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
        const int p =
            static_cast<int>(std::max_element(f.belief.begin(), f.belief.end()) - f.belief.begin());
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
            const size_t g =
                s == 0 ? f : t.NearestFrame(m.actions.TargetAngle(s - 1, t.frames[f].angle, range));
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
    if (ec)
      return absl::InternalError(
          absl::StrCat("cannot move ", dir.string(), " aside: ", ec.message()));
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
