// DAOR training on libtorch and its export into the serving formats.
#include "models/daor/daor.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numeric>
#include <random>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "models/aor/belief.h"
#include "models/aor_learn/observation.h"
#include "models/aor_learn/pipeline.h"

namespace rubi::aor::daor {
namespace {

namespace fs = std::filesystem;
using learn::ImageTrack;
using learn::Split;
using learn::TrackDataset;

double Seconds(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// The training frames as one tensor, with each track's frame range.
struct TrainFrames {
  torch::Tensor x;       // [N, 1, crop, crop]
  torch::Tensor labels;  // [N] int64
  std::vector<const ImageTrack*> tracks;
  std::vector<int64_t> first;  // index of each track's first frame in x
};

absl::StatusOr<TrainFrames> LoadFrames(const TrackDataset& ds, int crop) {
  TrainFrames f;
  std::vector<float> pixels;
  std::vector<int64_t> labels;
  const CnnShape shape{1, crop, crop};
  for (const ImageTrack& t : ds.tracks) {
    if (t.split != Split::kTrain) continue;
    f.tracks.push_back(&t);
    f.first.push_back(static_cast<int64_t>(labels.size()));
    for (const auto& fr : t.frames) {
      absl::StatusOr<cv::Mat> img = learn::LoadFrameImage(ds, fr);
      if (!img.ok()) return img.status();
      absl::StatusOr<std::vector<float>> x = learn::CnnCrop(*img, fr.bbox, shape);
      if (!x.ok()) {
        return absl::Status(x.status().code(),
                            absl::StrCat(ds.ImagePath(fr).string(), ": ", x.status().message()));
      }
      pixels.insert(pixels.end(), x->begin(), x->end());
      labels.push_back(t.label);
    }
  }
  const auto n = static_cast<int64_t>(labels.size());
  f.x = torch::from_blob(pixels.data(), {n, 1, crop, crop}, torch::kFloat32).clone();
  f.labels = torch::from_blob(labels.data(), {n}, torch::kInt64).clone();
  return f;
}

// Training-time nuisance: a shift of up to 4 pixels and a contrast /
// brightness change per image (test grasps differ in both).
torch::Tensor Augment(const torch::Tensor& x, std::mt19937_64& rng) {
  const int64_t n = x.size(0), h = x.size(2), w = x.size(3);
  constexpr int kShift = 4;
  torch::Tensor padded = torch::nn::functional::pad(
      x, torch::nn::functional::PadFuncOptions({kShift, kShift, kShift, kShift})
             .mode(torch::kReplicate));
  std::uniform_int_distribution<int> shift(0, 2 * kShift);
  std::uniform_real_distribution<float> contrast(0.8f, 1.2f), bright(-0.1f, 0.1f);
  std::vector<torch::Tensor> out;
  out.reserve(n);
  for (int64_t i = 0; i < n; ++i) {
    const int dy = shift(rng), dx = shift(rng);
    out.push_back(padded[i].slice(1, dy, dy + h).slice(2, dx, dx + w) * contrast(rng) +
                  bright(rng));
  }
  return torch::stack(out).clamp(0.0, 1.0);
}

// Half the typical frame spacing, as rubi-train's object models use.
double AngleTolerance(const TrackDataset& ds) {
  double spacing = 0;
  int n = 0;
  for (const auto& t : ds.tracks) {
    if (t.split == Split::kTrain && t.frames.size() > 1) {
      spacing += (t.frames.back().angle - t.frames.front().angle) / (t.frames.size() - 1);
      ++n;
    }
  }
  return n > 0 ? 0.5 * spacing / n : 0.01;
}

Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> ToMatrix(
    const torch::Tensor& t) {
  torch::Tensor c = t.detach().to(torch::kFloat32).contiguous().reshape({t.size(0), -1});
  Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> m(c.size(0), c.size(1));
  std::copy(c.data_ptr<float>(), c.data_ptr<float>() + c.numel(), m.data());
  return m;
}

Eigen::VectorXf ToVector(const torch::Tensor& t) {
  torch::Tensor c = t.detach().to(torch::kFloat32).contiguous();
  Eigen::VectorXf v(c.numel());
  std::copy(c.data_ptr<float>(), c.data_ptr<float>() + c.numel(), v.data());
  return v;
}

}  // namespace

absl::Status CheckDaorDataset(const TrackDataset& ds, const DaorOptions& o) {
  if (o.crop < 16 || o.crop > 96) {
    return absl::InvalidArgumentError(
        absl::StrCat("--crop is ", o.crop, "; the DAOR network reads 16 .. 96 pixel crops"));
  }
  if (!(o.td_into_cnn >= 0.0 && o.td_into_cnn <= 1.0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("td_into_cnn is ", o.td_into_cnn, "; it is a share of the gradient, 0 .. 1"));
  }
  if (o.iterations < 0 || o.warmup_epochs < 0 || o.episodes < 1 || o.episode_actions < 1 ||
      o.batch < 1) {
    return absl::InvalidArgumentError(
        "iterations and warm-up epochs must be >= 0; episodes, episode actions and batch >= 1");
  }
  std::vector<int> frames(ds.labels.size(), 0);
  for (const auto& t : ds.tracks) {
    if (t.split != Split::kTrain) continue;
    if (t.frames.size() < 2) {
      return absl::FailedPreconditionError(absl::StrCat(
          "dataset ", ds.dir.string(), ": training track ", t.id, " has ", t.frames.size(),
          " frame(s); DAOR's interaction sequences need at least 2 per track"));
    }
    frames[t.label] += static_cast<int>(t.frames.size());
  }
  for (size_t c = 0; c < frames.size(); ++c) {
    if (frames[c] < o.min_frames_per_label) {
      return absl::FailedPreconditionError(absl::StrFormat(
          "dataset %s is too small for the DAOR CNN: label '%s' has %d training frames, the "
          "network needs at least %d per label (--min-frames-per-label); add training grasps "
          "(rubi-train coil --train-grasps) or frames, or train rubi-train's HOG classifier "
          "instead; nothing was trained",
          ds.dir.string(), ds.labels[c], frames[c], o.min_frames_per_label));
    }
  }
  return absl::OkStatus();
}

DaorNetImpl::DaorNetImpl(int crop_, int num_labels_, int num_actions_)
    : crop(crop_), num_labels(num_labels_), num_actions(num_actions_) {
  namespace nn = torch::nn;
  conv1 = register_module("conv1",
                          nn::Conv2d(nn::Conv2dOptions(1, 8, 5).stride(2).padding(kPadding[0])));
  conv2 = register_module("conv2", nn::Conv2d(nn::Conv2dOptions(8, 16, 3).padding(kPadding[1])));
  conv3 = register_module("conv3", nn::Conv2d(nn::Conv2dOptions(16, 32, 3).padding(kPadding[2])));
  // crop / 2 (stride) / 2 / 2 / 2 (pools).
  const int side = ((crop + 1) / 2) / 8;
  fc1 = register_module("fc1", nn::Linear(32 * side * side, 64));
  fc2 = register_module("fc2", nn::Linear(64, num_labels));
  const int slots = num_actions + 1;
  q1 = register_module("q1", nn::Linear(num_labels * slots + num_labels, 128));
  q2 = register_module("q2", nn::Linear(128, 64));
  q3 = register_module("q3", nn::Linear(64, num_actions));
  log_alpha = register_parameter("log_alpha", torch::zeros({slots, num_labels, num_labels}));
}

torch::Tensor DaorNetImpl::Logits(const torch::Tensor& x) {
  torch::Tensor h = torch::max_pool2d(torch::relu(conv1->forward(x)), 2);
  h = torch::max_pool2d(torch::relu(conv2->forward(h)), 2);
  h = torch::max_pool2d(torch::relu(conv3->forward(h)), 2);
  h = torch::relu(fc1->forward(h.flatten(1)));
  return fc2->forward(h);
}

torch::Tensor DaorNetImpl::DirichletUpdate(const torch::Tensor& log_l, const torch::Tensor& belief,
                                           const torch::Tensor& slots) const {
  // The serving core's FlooredLog: max(b, 1e-4), renormalised.
  // Double precision, as the serving core (lgamma of large alpha in float
  // would be off by 1e-2 nats).
  torch::Tensor b = belief.to(torch::kFloat64).clamp_min(kDefaultProbabilityFloor);
  const torch::Tensor log_b = (b / b.sum(1, true)).log();  // [N, C]
  const torch::Tensor alpha =
      log_alpha.detach().to(torch::kFloat64).exp().index_select(0, slots);  // [N, C, C]
  const torch::Tensor log_norm = torch::lgamma(alpha.sum(-1)) - torch::lgamma(alpha).sum(-1);
  const torch::Tensor ld = log_norm + ((alpha - 1) * log_b.unsqueeze(1)).sum(-1);  // [N, C]
  const torch::Tensor onehot =
      torch::one_hot(slots, num_actions + 1).to(torch::kFloat64).unsqueeze(1);  // [N, 1, S]
  return log_l + ld.unsqueeze(2) * onehot;
}

torch::Tensor DaorNetImpl::State(const torch::Tensor& log_l, const torch::Tensor& belief) {
  return torch::cat({torch::softmax(log_l.flatten(1), 1).to(torch::kFloat32), belief}, 1);
}

torch::Tensor DaorNetImpl::Q(const torch::Tensor& state) {
  return q3->forward(torch::relu(q2->forward(torch::relu(q1->forward(state)))));
}

torch::Tensor DaorNetImpl::DirichletNll(const torch::Tensor& belief, const torch::Tensor& slots,
                                        const torch::Tensor& labels) const {
  torch::Tensor b = belief.detach().clamp_min(kDefaultProbabilityFloor);
  const torch::Tensor log_b = (b / b.sum(1, true)).log();
  const int64_t S = num_actions + 1;
  const torch::Tensor alpha = log_alpha.exp()
                                  .reshape({S * num_labels, num_labels})
                                  .index_select(0, slots * num_labels + labels);
  const torch::Tensor ll =
      torch::lgamma(alpha.sum(-1)) - torch::lgamma(alpha).sum(-1) + ((alpha - 1) * log_b).sum(-1);
  return -ll.mean();
}

absl::StatusOr<DaorTrained> TrainDaor(const TrackDataset& ds, const DaorOptions& o,
                                      const learn::Progress& progress) {
  auto log = [&](const std::string& s) {
    if (progress) progress(s);
  };
  if (absl::Status s = CheckDaorDataset(ds, o); !s.ok()) return s;
  torch::set_num_threads(o.threads);
  torch::manual_seed(o.seed);
  std::mt19937_64 rng(o.seed);

  absl::StatusOr<TrainFrames> frames = LoadFrames(ds, o.crop);
  if (!frames.ok()) return frames.status();
  const int C = static_cast<int>(ds.labels.size());
  const ActionSet actions = learn::MakeActions(/*absolute=*/false);
  const int A = static_cast<int>(actions.size());
  const int S = A + 1;
  const double tolerance = AngleTolerance(ds);

  DaorTrained out;
  out.net = DaorNet(o.crop, C, A);
  DaorNetImpl& net = *out.net;
  std::vector<torch::Tensor> weights;
  for (auto& p : net.named_parameters()) {
    if (p.key() != "log_alpha") weights.push_back(p.value());
  }
  torch::optim::Adam opt(weights, torch::optim::AdamOptions(o.lr).weight_decay(o.weight_decay));
  torch::optim::Adam alpha_opt(std::vector<torch::Tensor>{net.log_alpha},
                               torch::optim::AdamOptions(o.alpha_lr));

  // 1. Warm-up on eq. 5.1 alone, so that the Dirichlet layer starts from
  //    informative beliefs.
  const auto t0 = std::chrono::steady_clock::now();
  const int64_t N = frames->x.size(0);
  for (int e = 0; e < o.warmup_epochs; ++e) {
    std::vector<int64_t> order(N);
    std::iota(order.begin(), order.end(), 0);
    std::shuffle(order.begin(), order.end(), rng);
    const torch::Tensor idx = torch::tensor(order, torch::kInt64);
    double total = 0;
    for (int64_t b0 = 0; b0 < N; b0 += o.batch) {
      const torch::Tensor ib = idx.slice(0, b0, std::min<int64_t>(N, b0 + o.batch));
      const torch::Tensor x = Augment(frames->x.index_select(0, ib), rng);
      torch::Tensor loss =
          torch::nn::functional::cross_entropy(net.Logits(x), frames->labels.index_select(0, ib));
      opt.zero_grad();
      loss.backward();
      opt.step();
      total += loss.item<double>() * ib.size(0);
    }
    log(absl::StrFormat("daor: warm-up epoch %d/%d, cross entropy %.3f", e + 1, o.warmup_epochs,
                        total / N));
  }
  // Maximum-likelihood alpha per object from the warmed-up beliefs, every
  // slot alike; the joint phase refines each slot by eq. 5.11.
  {
    torch::NoGradGuard ng;
    const torch::Tensor probs = torch::softmax(net.Logits(frames->x), 1).contiguous();
    std::vector<std::vector<std::vector<float>>> by_label(C);
    const float* p = probs.data_ptr<float>();
    const int64_t* y = frames->labels.data_ptr<int64_t>();
    for (int64_t i = 0; i < N; ++i) by_label[y[i]].emplace_back(p + i * C, p + (i + 1) * C);
    torch::Tensor la = torch::zeros({S, C, C});
    for (int c = 0; c < C; ++c) {
      const std::vector<double> a = FitDirichlet(by_label[c], std::vector<double>(C, 1.0), 150);
      for (int s = 0; s < S; ++s) {
        for (int k = 0; k < C; ++k) la[s][c][k] = std::log(a[k]);
      }
    }
    net.log_alpha.copy_(la);
  }
  out.warmup_seconds = Seconds(t0);

  // 2. Joint training on interaction sequences (eq. 5.10 + 5.11).
  const auto t1 = std::chrono::steady_clock::now();
  const int E = o.episodes, T = o.episode_actions;
  std::uniform_int_distribution<size_t> pick_track(0, frames->tracks.size() - 1);
  std::uniform_real_distribution<double> unif(0.0, 1.0);
  for (int it = 0; it < o.iterations; ++it) {
    const double eps =
        o.epsilon_start + (o.epsilon_end - o.epsilon_start) *
                              (o.iterations > 1 ? static_cast<double>(it) / (o.iterations - 1) : 1);
    std::vector<size_t> track(E), frame(E);
    std::vector<std::vector<double>> visited(E);
    std::vector<int64_t> labels(E);
    for (int e = 0; e < E; ++e) {
      track[e] = pick_track(rng);
      frame[e] = std::uniform_int_distribution<size_t>(
          0, frames->tracks[track[e]]->frames.size() - 1)(rng);
      labels[e] = frames->tracks[track[e]]->label;
    }
    const torch::Tensor y = torch::tensor(labels, torch::kInt64);
    std::vector<int64_t> slots(E, 0);
    torch::Tensor log_l = torch::zeros({E, C, S}, torch::kFloat64);
    std::vector<torch::Tensor> q_taken, rewards, next_max, views, view_slots;
    torch::Tensor ce = torch::zeros({});
    for (int k = 0; k <= T; ++k) {
      std::vector<int64_t> idx(E);
      for (int e = 0; e < E; ++e) {
        idx[e] = frames->first[track[e]] + static_cast<int64_t>(frame[e]);
        visited[e].push_back(frames->tracks[track[e]]->frames[frame[e]].angle);
      }
      const torch::Tensor x =
          Augment(frames->x.index_select(0, torch::tensor(idx, torch::kInt64)), rng);
      const torch::Tensor logits = net.Logits(x);
      ce = ce + torch::nn::functional::cross_entropy(logits, y);
      const torch::Tensor b_ce = torch::softmax(logits, 1);
      // Same value; the TD gradient into the CNN scaled by td_into_cnn.
      const torch::Tensor belief =
          o.td_into_cnn == 1.0 ? b_ce
                               : b_ce * o.td_into_cnn + b_ce.detach() * (1.0 - o.td_into_cnn);
      const torch::Tensor slot_t = torch::tensor(slots, torch::kInt64);
      views.push_back(belief);
      view_slots.push_back(slot_t);
      log_l = net.DirichletUpdate(log_l, belief, slot_t);
      // eq. 5.12 on the fused label.
      const torch::Tensor right = log_l.sum(2).argmax(1).eq(y).to(torch::kFloat32);
      if (k > 0) rewards.push_back(right * 2 - 1);
      if (k == T) break;
      const torch::Tensor q = net.Q(DaorNetImpl::State(log_l, belief));  // [E, A]
      // Allowed actions (rubid's non-repeated visits) and epsilon-greedy.
      torch::Tensor mask = torch::ones({E, A}, torch::kBool);
      std::vector<int64_t> chosen(E);
      const torch::Tensor qd = q.detach().contiguous();
      const float* qv = qd.data_ptr<float>();
      for (int e = 0; e < E; ++e) {
        const ImageTrack& tr = *frames->tracks[track[e]];
        const AngleRange& range = ds.arm_range[static_cast<int>(tr.arm)];
        const double cur = tr.frames[frame[e]].angle;
        std::vector<int> allowed;
        for (int a = 0; a < A; ++a) {
          const double target = actions.TargetAngle(a, cur, range);
          bool ok = true;
          for (double v : visited[e]) ok &= std::abs(target - v) > tolerance;
          mask[e][a] = ok;
          if (ok) allowed.push_back(a);
        }
        if (allowed.empty()) {  // everything seen: any action (the sequence goes on)
          for (int a = 0; a < A; ++a) allowed.push_back(a);
          mask[e].fill_(true);
        }
        int a = allowed[0];
        if (unif(rng) < eps) {
          a = allowed[std::uniform_int_distribution<size_t>(0, allowed.size() - 1)(rng)];
        } else {
          for (int c : allowed) {
            if (qv[e * A + c] > qv[e * A + a]) a = c;
          }
        }
        chosen[e] = a;
        frame[e] = tr.NearestFrame(actions.TargetAngle(a, cur, range));
        // The slot is the action that explains the move to the frame actually
        // reached, as rubid's Episode assigns it (the frame grid need not
        // land on the target).
        slots[e] =
            static_cast<int64_t>(actions.NearestAction(cur, tr.frames[frame[e]].angle, range)) + 1;
      }
      const torch::Tensor ct = torch::tensor(chosen, torch::kInt64);
      q_taken.push_back(q.gather(1, ct.unsqueeze(1)).squeeze(1));
      if (k > 0) next_max.push_back(qd.masked_fill(~mask, -1e9).amax(1));
    }
    // TD targets: r_{k+1} + gamma max_a Q(s_{k+1}, a) (none after the last).
    torch::Tensor td = torch::zeros({});
    for (int k = 0; k < T; ++k) {
      torch::Tensor target = rewards[k];
      if (k + 1 < T) target = target + o.gamma * next_max[k];
      td = td + (target.detach() - q_taken[k]).pow(2).mean();
    }
    ce = ce / (T + 1);
    td = td / T;
    torch::Tensor loss = ce + td;
    opt.zero_grad();
    loss.backward();
    opt.step();
    // eq. 5.11 on this iteration's beliefs, in their slots.
    torch::Tensor nll =
        net.DirichletNll(torch::cat(views), torch::cat(view_slots), y.repeat({T + 1}));
    alpha_opt.zero_grad();
    nll.backward();
    alpha_opt.step();
    out.losses.push_back(loss.item<double>());
    if ((it + 1) % 25 == 0 || it + 1 == o.iterations) {
      log(
          absl::StrFormat("daor: iteration %d/%d, cross entropy %.3f, TD %.3f, Dirichlet NLL "
                          "%.1f, epsilon %.2f, %.0fs",
                          it + 1, o.iterations, ce.item<double>(), td.item<double>(),
                          nll.item<double>(), eps, Seconds(t1)));
    }
  }
  out.joint_seconds = Seconds(t1);
  {
    torch::NoGradGuard ng;
    const torch::Tensor pred = net.Logits(frames->x).argmax(1);
    out.train_accuracy = pred.eq(frames->labels).to(torch::kFloat64).mean().item<double>();
  }

  ObjectModel& m = out.model;
  m.name = o.name;
  m.description = "DAOR (chapter 5): CNN + Dirichlet belief layer + Q-network, trained jointly";
  m.provenance = absl::StrCat("trained by rubi-train-daor (libtorch ", TORCH_VERSION, ") on ",
                              ds.dir.filename().string(), ", seed ", o.seed);
  m.labels = ds.labels;
  m.actions = actions;
  m.arm_range = ds.arm_range;
  m.angle_tolerance = tolerance;
  m.dirichlet = ExportDirichlet(net);
  LearnedPolicy p;
  p.kind = LearnedPolicy::Kind::kQNetwork;
  p.description = "DAOR Q-network on the Dirichlet state (eq. 5.9), trained jointly with the CNN";
  p.qnet = std::make_shared<QNetworkWeights>(ExportQNetwork(net));
  m.learned_policies["daor"] = std::move(p);
  m.default_policy = "daor";
  out.cnn = ExportConvNet(net);
  if (absl::Status s = m.Validate(); !s.ok()) {
    return absl::InternalError(absl::StrCat("exported DAOR model is invalid: ", s.message()));
  }
  return out;
}

ConvNet ExportConvNet(DaorNetImpl& net) {
  ConvNet c;
  c.input = CnnShape{1, net.crop, net.crop};
  // Kernel and stride from the module; padding as the constructor sets it
  // (libtorch 1.13 keeps it in a c10::variant).
  auto conv = [&](torch::nn::Conv2d& m, int padding) {
    CnnLayer l;
    l.type = CnnLayer::Type::kConv;
    l.relu = true;
    l.kernel = static_cast<int>(m->options.kernel_size()->at(0));
    l.stride = static_cast<int>(m->options.stride()->at(0));
    l.padding = padding;
    l.weight = ToMatrix(m->weight);
    l.bias = ToVector(m->bias);
    c.layers.push_back(std::move(l));
    CnnLayer pool;
    pool.type = CnnLayer::Type::kMaxPool;
    pool.pool = 2;
    c.layers.push_back(std::move(pool));
  };
  conv(net.conv1, DaorNetImpl::kPadding[0]);
  conv(net.conv2, DaorNetImpl::kPadding[1]);
  conv(net.conv3, DaorNetImpl::kPadding[2]);
  for (auto* fc : {&net.fc1, &net.fc2}) {
    CnnLayer l;
    l.type = CnnLayer::Type::kDense;
    l.relu = fc == &net.fc1;
    l.weight = ToMatrix((*fc)->weight);
    l.bias = ToVector((*fc)->bias);
    c.layers.push_back(std::move(l));
  }
  return c;
}

QNetworkWeights ExportQNetwork(DaorNetImpl& net) {
  QNetworkWeights q;
  q.input = PolicyInput::kDirichletState;
  for (auto* fc : {&net.q1, &net.q2, &net.q3}) {
    DenseLayer l;
    l.weight = ToMatrix((*fc)->weight);
    l.bias = ToVector((*fc)->bias);
    l.activation = fc == &net.q3 ? Activation::kLinear : Activation::kRelu;
    q.layers.push_back(std::move(l));
  }
  return q;
}

DirichletParams ExportDirichlet(const DaorNetImpl& net) {
  DirichletParams d;
  d.num_slots = net.num_actions + 1;
  d.num_labels = net.num_labels;
  const torch::Tensor a = net.log_alpha.detach().to(torch::kFloat64).exp().contiguous();
  d.alpha.assign(a.data_ptr<double>(), a.data_ptr<double>() + a.numel());
  d.ComputeNormalisers();
  return d;
}

absl::Status SaveDaorModelDir(const DaorTrained& t, const fs::path& dir, const std::string& card) {
  const fs::path parent = dir.parent_path().empty() ? fs::path(".") : dir.parent_path();
  const fs::path staging = parent / absl::StrCat(".", dir.filename().string(), ".staging");
  const fs::path old = parent / absl::StrCat(".", dir.filename().string(), ".old");
  std::error_code ec;
  fs::remove_all(staging, ec);
  fs::remove_all(old, ec);
  if (absl::Status s = SaveObjectModel(t.model, staging, card); !s.ok()) return s;
  if (absl::Status s = learn::SaveCnnClassifier(t.model.labels, t.cnn, 1.0, staging); !s.ok()) {
    fs::remove_all(staging, ec);
    return s;
  }
  const bool had = fs::exists(dir, ec);
  if (had) {
    fs::rename(dir, old, ec);
    if (ec)
      return absl::InternalError(
          absl::StrCat("cannot move ", dir.string(), " aside: ", ec.message()));
  }
  fs::rename(staging, dir, ec);
  if (ec) {
    if (had) fs::rename(old, dir, ec);
    return absl::InternalError(
        absl::StrCat("cannot rename ", staging.string(), " into ", dir.string()));
  }
  fs::remove_all(old, ec);
  return absl::OkStatus();
}

}  // namespace rubi::aor::daor
