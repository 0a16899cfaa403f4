// DQL, Belief Tree Search, rollouts and LSTM training on belief tracks.
#include "models/aor_learn/learners.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <memory>
#include <random>

#include "absl/strings/str_format.h"
#include "models/aor/belief.h"
#include "models/aor/policy.h"
#include "models/aor_learn/nets.h"

namespace rubi::aor::learn {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

const AngleRange& RangeOf(const ObjectModel& m, const BeliefTrack& t) {
  return m.arm_range[static_cast<int>(t.arm)];
}

double L1(const std::vector<double>& a, const std::vector<double>& b) {
  double s = 0;
  for (size_t i = 0; i < a.size(); ++i) s += std::abs(a[i] - b[i]);
  return s;
}

std::string Eta(std::chrono::steady_clock::time_point start, double done) {
  const double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return absl::StrFormat("%.0f%% elapsed %.1fs ETA %.1fs", 100 * done, el,
                         done > 0 ? el * (1 - done) / done : 0.0);
}

}  // namespace

void SimState::Start(const BeliefTrack* t, size_t f) {
  track = t;
  visited.clear();
  log_post.assign(t->frames[0].belief.size(), 0.0);
  Observe(f);
}

void SimState::Observe(size_t f) {
  frame = f;
  const BeliefFrame& fr = track->frames[f];
  visited.push_back(fr.angle);
  double mx = -INFINITY;
  for (size_t c = 0; c < log_post.size(); ++c) {
    log_post[c] += std::log(std::max<double>(fr.belief[c], kDefaultProbabilityFloor));
    mx = std::max(mx, log_post[c]);
  }
  posterior.resize(log_post.size());
  double s = 0;
  for (size_t c = 0; c < log_post.size(); ++c) {
    log_post[c] -= mx;
    s += posterior[c] = std::exp(log_post[c]);
  }
  for (double& p : posterior) p /= s;
}

bool SimState::Correct() const {
  return std::max_element(posterior.begin(), posterior.end()) - posterior.begin() == track->label;
}

std::vector<bool> AllowedActions(const ObjectModel& m, const SimState& s) {
  std::vector<bool> ok(m.actions.size(), true);
  const double cur = s.track->frames[s.frame].angle;
  for (size_t a = 0; a < ok.size(); ++a) {
    const double t = m.actions.TargetAngle(a, cur, RangeOf(m, *s.track));
    for (double v : s.visited) {
      if (std::abs(t - v) <= m.angle_tolerance) ok[a] = false;
    }
  }
  return ok;
}

std::vector<float> StateFeatures(const ObjectModel& m, const SimState& s, PolicyInput input) {
  if (input == PolicyInput::kPosterior) return {s.posterior.begin(), s.posterior.end()};
  const std::vector<bool> allowed = AllowedActions(m, s);
  std::unique_ptr<bool[]> mask(new bool[allowed.size()]);
  for (size_t a = 0; a < allowed.size(); ++a) mask[a] = allowed[a];
  PolicyContext ctx;
  ctx.model = &m;
  ctx.arm = s.track->arm;
  ctx.current_angle = s.track->frames[s.frame].angle;
  ctx.posterior = s.posterior;
  ctx.allowed = std::span<const bool>(mask.get(), allowed.size());
  std::vector<float> out;
  PosteriorContextFeatures(ctx, input == PolicyInput::kRankedContext, &out);
  return out;
}

size_t ActionFrame(const ObjectModel& m, const SimState& s, int a) {
  const double cur = s.track->frames[s.frame].angle;
  return s.track->NearestFrame(m.actions.TargetAngle(a, cur, RangeOf(m, *s.track)));
}

QNetworkWeights TrainDql(const ObjectModel& m, const std::vector<BeliefTrack>& train,
                         const DqlOptions& o, const Progress& progress) {
  const int C = m.num_labels(), A = static_cast<int>(m.actions.size());
  Mlp q({C, o.hidden, o.hidden, A}, o.seed);
  std::mt19937_64 rng(o.seed + 11);
  struct Tr {
    std::vector<float> s, s2;
    std::vector<bool> allowed2;
    int a;
    float r;
    bool terminal;
  };
  std::vector<Tr> replay;
  const size_t kReplay = 20000;
  size_t replay_pos = 0;
  auto feat = [](const SimState& s) {
    return std::vector<float>(s.posterior.begin(), s.posterior.end());
  };
  auto forward1 = [&](const std::vector<float>& x) {
    return q.Forward(Eigen::Map<const Eigen::MatrixXf>(x.data(), C, 1));
  };
  const auto start = std::chrono::steady_clock::now();
  SimState s;
  for (int it = 0; it < o.iterations; ++it) {
    const double eps = std::max(0.1, 1.0 - static_cast<double>(it) / (0.6 * o.iterations));
    const BeliefTrack& t = train[rng() % train.size()];
    s.Start(&t, rng() % t.frames.size());
    for (int k = 0; k < o.play_length; ++k) {
      const std::vector<bool> allowed = AllowedActions(m, s);
      std::vector<int> idx;
      for (int a = 0; a < A; ++a)
        if (allowed[a]) idx.push_back(a);
      if (idx.empty()) break;
      Tr tr;
      tr.s = feat(s);
      if (std::uniform_real_distribution<double>(0, 1)(rng) < eps) {
        tr.a = idx[rng() % idx.size()];
      } else {
        const Eigen::MatrixXf qv = forward1(tr.s);
        tr.a = idx[0];
        for (int a : idx)
          if (qv(a, 0) > qv(tr.a, 0)) tr.a = a;
      }
      s.Observe(ActionFrame(m, s, tr.a));
      tr.r = static_cast<float>(s.Correct() ? o.reward : -o.reward);
      tr.s2 = feat(s);
      tr.allowed2 = AllowedActions(m, s);
      tr.terminal = k + 1 == o.play_length ||
                    std::none_of(tr.allowed2.begin(), tr.allowed2.end(), [](bool b) { return b; });
      if (replay.size() < kReplay) {
        replay.push_back(std::move(tr));
      } else {
        replay[replay_pos++ % kReplay] = std::move(tr);
      }
    }
    if (replay.size() < static_cast<size_t>(o.batch)) continue;
    // One minibatch update; targets from the current network (no target net,
    // as the dissertation's Q-learning).
    const int B = o.batch;
    Eigen::MatrixXf x(C, B), x2(C, B);
    std::vector<const Tr*> batch(B);
    for (int b = 0; b < B; ++b) {
      batch[b] = &replay[rng() % replay.size()];
      x.col(b) = Eigen::Map<const Eigen::VectorXf>(batch[b]->s.data(), C);
      x2.col(b) = Eigen::Map<const Eigen::VectorXf>(batch[b]->s2.data(), C);
    }
    const Eigen::MatrixXf q2 = q.Forward(x2);
    const Eigen::MatrixXf q1 = q.Forward(x);
    Eigen::MatrixXf d = Eigen::MatrixXf::Zero(A, B);
    for (int b = 0; b < B; ++b) {
      float target = batch[b]->r;
      if (!batch[b]->terminal) {
        float best = -INFINITY;
        for (int a = 0; a < A; ++a)
          if (batch[b]->allowed2[a]) best = std::max(best, q2(a, b));
        target += static_cast<float>(o.gamma) * best;
      }
      d(batch[b]->a, b) = (q1(batch[b]->a, b) - target) / B;
    }
    const float lr = static_cast<float>(o.lr * (it > o.iterations * 0.75 ? 0.1 : 1.0));
    q.params().AdamStep(q.Backward(d), lr);
    if (progress && (it + 1) % 1000 == 0) {
      progress(absl::StrFormat("dql: %d/%d plays, %s", it + 1, o.iterations,
                               Eta(start, (it + 1.0) / o.iterations)));
    }
  }
  return q.ToWeights(PolicyInput::kPosterior);
}

double BtsDelta(const BtsOptions& o) {
  return o.epsilon * (1 - o.gamma) * (1 - o.gamma) / (2 * o.reward);
}
int BtsHeight(const BtsOptions& o) {
  const double h = std::log((1 - o.gamma) * o.epsilon / (2 * o.reward)) / std::log(o.gamma);
  return std::max(1, static_cast<int>(std::ceil(h - 1e-9)));
}

namespace {

// Largest allowed (non-NaN) action value; -infinity when none is allowed.
double MaxQ(const std::vector<double>& q) {
  double v = -INFINITY;
  for (double x : q)
    if (!std::isnan(x)) v = std::max(v, x);
  return v;
}

struct Node {
  std::vector<double> belief;
  double value = 0;
  std::vector<double> q;  // NaN when not allowed
};

class Tree {
 public:
  Tree(const ObjectModel& m, const BtsOptions& o, int height, double delta)
      : m_(m), o_(o), h_(height), delta_(delta), levels_(height + 1) {}

  // Expands state s at `level`; returns Q per action.
  std::vector<double> Expand(const SimState& s, int level) {
    const int A = static_cast<int>(m_.actions.size());
    std::vector<double> q(A, kNaN);
    if (level >= h_) return q;
    const std::vector<bool> allowed = AllowedActions(m_, s);
    for (int a = 0; a < A; ++a) {
      if (!allowed[a]) continue;
      SimState child = s;
      child.Observe(ActionFrame(m_, s, a));
      const double r = child.Correct() ? o_.reward : -o_.reward;
      double v = 0;
      if (level + 1 < h_) {
        const int found = Find(child.posterior, level + 1);
        if (found >= 0) {
          v = levels_[level + 1][found].value;
        } else {
          const size_t id = levels_[level + 1].size();
          levels_[level + 1].push_back(Node{child.posterior, 0, {}});
          std::vector<double> cq = Expand(child, level + 1);
          const double mq = MaxQ(cq);
          const double best = std::isfinite(mq) ? mq : 0.0;
          levels_[level + 1][id].value = best;
          levels_[level + 1][id].q = std::move(cq);
          v = best;
        }
      }
      q[a] = r + o_.gamma * v;
    }
    return q;
  }
  // Nearest node within delta at `level` (-1: none).
  int Find(const std::vector<double>& b, int level) const {
    int best = -1;
    double bd = delta_;
    for (size_t i = 0; i < levels_[level].size(); ++i) {
      const double d = L1(levels_[level][i].belief, b);
      if (d <= bd) best = static_cast<int>(i), bd = d;
    }
    return best;
  }
  // Nearest node at `level` regardless of delta (-1 when the level is empty).
  int Nearest(const std::vector<double>& b, int level) const {
    int best = -1;
    double bd = INFINITY;
    for (size_t i = 0; i < levels_[level].size(); ++i) {
      const double d = L1(levels_[level][i].belief, b);
      if (d < bd) best = static_cast<int>(i), bd = d;
    }
    return best;
  }
  const Node& node(int level, int i) const { return levels_[level][i]; }
  size_t Size() const {
    size_t n = 0;
    for (const auto& l : levels_) n += l.size();
    return n;
  }

 private:
  const ObjectModel& m_;
  const BtsOptions& o_;
  int h_;
  double delta_;
  std::vector<std::vector<Node>> levels_;
};

std::vector<double> Softmax(const std::vector<double>& q, double t) {
  std::vector<double> p(q.size(), 0.0);
  double mx = -INFINITY, s = 0;
  for (double x : q)
    if (!std::isnan(x)) mx = std::max(mx, x);
  for (size_t a = 0; a < q.size(); ++a) {
    if (!std::isnan(q[a])) s += p[a] = std::exp((q[a] - mx) / t);
  }
  for (double& x : p) x = s > 0 ? x / s : 0;
  return p;
}

}  // namespace

std::vector<double> OnlineBtsQ(const ObjectModel& m, const std::vector<BeliefTrack>& train,
                               const SimState& s, const BtsOptions& o, int remaining) {
  const int A = static_cast<int>(m.actions.size());
  const double cur = s.track->frames[s.frame].angle;
  std::vector<std::pair<double, std::pair<size_t, size_t>>> nb;
  for (size_t t = 0; t < train.size(); ++t) {
    const size_t f = train[t].NearestFrame(cur);
    if (std::abs(train[t].frames[f].angle - cur) > m.angle_tolerance) continue;
    SimState one;
    one.Start(&train[t], f);
    nb.push_back({L1(one.posterior, s.posterior), {t, f}});
  }
  const size_t k = std::min(nb.size(), static_cast<size_t>(std::max(1, o.pool_nearest)));
  std::partial_sort(nb.begin(), nb.begin() + k, nb.end());
  const int h = std::min({BtsHeight(o), o.max_height, std::max(1, remaining)});
  Tree tree(m, o, h, BtsDelta(o));
  std::vector<double> qsum(A, 0.0), qn(A, 0.0);
  for (size_t i = 0; i < k; ++i) {
    SimState hyp = s;
    hyp.track = &train[nb[i].second.first];
    hyp.frame = nb[i].second.second;
    const std::vector<double> q = tree.Expand(hyp, 0);
    for (int a = 0; a < A; ++a)
      if (!std::isnan(q[a])) qsum[a] += q[a], qn[a] += 1;
  }
  const std::vector<bool> allowed = AllowedActions(m, s);
  std::vector<double> q(A, kNaN);
  for (int a = 0; a < A; ++a)
    if (allowed[a] && qn[a] > 0) q[a] = qsum[a] / qn[a];
  return q;
}

std::vector<double> BtsRootQ(const ObjectModel& m, const std::vector<BeliefTrack>& train,
                             size_t track, size_t frame, const BtsOptions& o) {
  const int h = std::min(BtsHeight(o), o.max_height);
  Tree tree(m, o, h, BtsDelta(o));
  SimState s;
  s.Start(&train[track], frame);
  return tree.Expand(s, 0);
}

BtsResult RunBts(const ObjectModel& m, const std::vector<BeliefTrack>& train, const BtsOptions& o,
                 const Progress& progress) {
  BtsResult res;
  res.delta = BtsDelta(o);
  res.height = std::min(BtsHeight(o), o.max_height);
  const int A = static_cast<int>(m.actions.size());
  struct Img {
    size_t track, frame;
  };
  std::vector<Img> imgs;
  std::vector<std::vector<double>> first;  // belief after observing the image alone
  for (size_t t = 0; t < train.size(); ++t) {
    res.image_weight.emplace_back(train[t].frames.size(), 0.0f);
    for (size_t f = 0; f < train[t].frames.size(); ++f) {
      imgs.push_back({t, f});
      SimState s;
      s.Start(&train[t], f);
      first.push_back(s.posterior);
    }
  }
  std::vector<std::vector<double>> wsum(train.size()), wcount(train.size());
  for (size_t t = 0; t < train.size(); ++t) {
    wsum[t].assign(train[t].frames.size(), 0.0);
    wcount[t].assign(train[t].frames.size(), 0.0);
  }
  std::mt19937_64 rng(o.seed + 101);
  const auto start = std::chrono::steady_clock::now();
  double total_nodes = 0;
  const size_t stride = static_cast<size_t>(std::max(1, o.root_stride));
  for (size_t r = 0; r < imgs.size(); r += stride) {
    ++res.roots;
    // delta(b0): the root and its nearest neighbours within delta.
    std::vector<std::pair<double, size_t>> nb;
    const double root_angle = train[imgs[r].track].frames[imgs[r].frame].angle;
    for (size_t j = 0; j < imgs.size(); ++j) {
      if (o.pool_same_angle && j != r &&
          std::abs(train[imgs[j].track].frames[imgs[j].frame].angle - root_angle) >
              m.angle_tolerance)
        continue;
      nb.push_back({L1(first[j], first[r]), j});
    }
    std::sort(nb.begin(), nb.end());
    size_t keep = 0;
    while (keep < nb.size() && nb[keep].first <= res.delta) ++keep;
    keep = std::min(static_cast<size_t>(o.max_neighbours),
                    std::max(keep, static_cast<size_t>(o.pool_nearest)));
    nb.resize(std::min(keep, nb.size()));
    Tree tree(m, o, res.height, res.delta);
    std::vector<double> qsum(A, 0.0), qn(A, 0.0);
    std::vector<double> own_q;
    for (const auto& [d, j] : nb) {
      SimState s;
      s.Start(&train[imgs[j].track], imgs[j].frame);
      const std::vector<double> q = tree.Expand(s, 0);
      if (j == r) own_q = q;
      for (int a = 0; a < A; ++a) {
        if (!std::isnan(q[a])) qsum[a] += q[a], qn[a] += 1;
      }
    }
    std::vector<double> root_q(A, kNaN);
    for (int a = 0; a < A; ++a) {
      if (!std::isnan(own_q[a])) root_q[a] = qsum[a] / qn[a];  // pool only actions the root allows
    }
    const double v = MaxQ(root_q);
    {
      double lo = INFINITY, hi = -INFINITY;
      for (double x : root_q)
        if (!std::isnan(x)) lo = std::min(lo, x), hi = std::max(hi, x);
      res.informative_roots += hi - lo > 1e-9;
    }
    res.root_q.push_back(root_q);
    res.root_values.push_back(std::isfinite(v) ? v : 0.0);
    const double nodes = static_cast<double>(tree.Size()) + 1;
    total_nodes += nodes;
    res.max_nodes = std::max(res.max_nodes, nodes);
    // Rollouts from this root along its own track.
    for (int k = 0; k < o.rollouts_per_root; ++k) {
      SimState s;
      s.Start(&train[imgs[r].track], imgs[r].frame);
      Rollout ro;
      ro.root_track = imgs[r].track;
      std::vector<double> q = root_q;
      for (int level = 0; level < res.height; ++level) {
        const std::vector<double> p = Softmax(q, o.softmax_temperature);
        double u = std::uniform_real_distribution<double>(0, 1)(rng), acc = 0;
        int a = -1;
        for (int i = 0; i < A; ++i) {
          if (p[i] <= 0) continue;
          acc += p[i];
          a = i;
          if (u <= acc) break;
        }
        if (a < 0) break;
        ro.inputs.push_back(StateFeatures(m, s, o.input));
        ro.actions.push_back(a);
        {
          // When every allowed action has the same value the step teaches nothing.
          double lo = INFINITY, hi = -INFINITY;
          for (double x : q)
            if (!std::isnan(x)) lo = std::min(lo, x), hi = std::max(hi, x);
          ro.targets.push_back(hi - lo > 1e-9 ? std::vector<float>(p.begin(), p.end())
                                              : std::vector<float>());
        }
        const std::vector<double> prev = s.posterior;
        const size_t f = ActionFrame(m, s, a);
        s.Observe(f);
        ro.rewards.push_back(static_cast<float>(s.Correct() ? o.reward : -o.reward));
        ro.behaviour.push_back(static_cast<float>(p[a]));
        // Q and value of the new state: replanned, or the nearest node's at
        // that level (eq. 6.15 below needs the value).
        const int lvl = level + 1;
        bool more = lvl < res.height;
        double vnext = s.Correct() ? o.reward : -o.reward;
        if (more && o.replan) {
          q = OnlineBtsQ(m, train, s, o, res.height - lvl);
          if (const double v = MaxQ(q); std::isfinite(v)) vnext = v;
        } else if (more) {
          const int node = tree.Nearest(s.posterior, lvl);
          more = node >= 0;
          if (more) q = tree.node(lvl, node).q, vnext = tree.node(lvl, node).value;
        }
        if (more) {
          // A nearest node may have another history: keep only what this
          // rollout may still do (non-repeated visits).
          const std::vector<bool> allowed = AllowedActions(m, s);
          for (int i = 0; i < A; ++i)
            if (!allowed[i] || q[i] != q[i]) q[i] = kNaN;
        }
        const double vmin = -o.reward / (1 - o.gamma);
        wsum[imgs[r].track][f] += p[a] * prev[train[imgs[r].track].label] * (vnext - vmin);
        wcount[imgs[r].track][f] += 1;
        if (!more || std::all_of(q.begin(), q.end(), [](double x) { return std::isnan(x); })) break;
      }
      if (!ro.actions.empty()) res.rollouts.push_back(std::move(ro));
    }
    if (progress && (res.roots % 500 == 0 || r + stride >= imgs.size())) {
      progress(absl::StrFormat("bts: %d/%d roots, mean tree %.1f nodes, %s", r + 1, imgs.size(),
                               total_nodes / res.roots, Eta(start, (r + 1.0) / imgs.size())));
    }
  }
  res.mean_nodes = total_nodes / std::max(1, res.roots);
  res.ms_per_root =
      1000.0 * std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() /
      std::max(1, res.roots);
  for (size_t t = 0; t < train.size(); ++t) {
    for (size_t f = 0; f < train[t].frames.size(); ++f) {
      res.image_weight[t][f] =
          wcount[t][f] > 0 ? static_cast<float>(wsum[t][f] / wcount[t][f]) : 0.0f;
    }
  }
  return res;
}

}  // namespace rubi::aor::learn
