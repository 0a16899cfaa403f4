// MLP and LSTM forward / backward passes.
#include "models/aor_learn/nets.h"

#include <cmath>
#include <random>

namespace rubi::aor::learn {
namespace {

Eigen::MatrixXf RandMat(int r, int c, float scale, std::mt19937_64& rng) {
  std::uniform_real_distribution<float> u(-scale, scale);
  Eigen::MatrixXf m(r, c);
  for (int i = 0; i < m.size(); ++i) m.data()[i] = u(rng);
  return m;
}

Eigen::MatrixXf Sigmoid(const Eigen::MatrixXf& x) {
  return (1.0f / (1.0f + (-x.array()).exp())).matrix();
}

}  // namespace

void Params::AdamStep(const std::vector<Eigen::MatrixXf>& grads, float lr) {
  if (m.empty()) {
    for (auto* t : tensors) {
      m.push_back(Eigen::MatrixXf::Zero(t->rows(), t->cols()));
      v.push_back(Eigen::MatrixXf::Zero(t->rows(), t->cols()));
    }
  }
  ++step;
  const float b1 = 0.9f, b2 = 0.999f;
  const float c1 = 1 - std::pow(b1, step), c2 = 1 - std::pow(b2, step);
  for (size_t i = 0; i < tensors.size(); ++i) {
    m[i] = b1 * m[i] + (1 - b1) * grads[i];
    v[i] = b2 * v[i] + (1 - b2) * grads[i].cwiseProduct(grads[i]);
    tensors[i]->array() -= lr * (m[i].array() / c1) / ((v[i].array() / c2).sqrt() + 1e-8f);
  }
}

Mlp::Mlp(const std::vector<int>& sizes, uint64_t seed) {
  std::mt19937_64 rng(seed);
  for (size_t l = 0; l + 1 < sizes.size(); ++l) {
    w_.push_back(RandMat(sizes[l + 1], sizes[l], std::sqrt(6.0f / (sizes[l] + sizes[l + 1])), rng));
    b_.push_back(Eigen::MatrixXf::Zero(sizes[l + 1], 1));
  }
  for (size_t l = 0; l < w_.size(); ++l) {
    params_.tensors.push_back(&w_[l]);
    params_.tensors.push_back(&b_[l]);
  }
}

Eigen::MatrixXf Mlp::Forward(const Eigen::MatrixXf& x) {
  acts_.assign(1, x);
  for (size_t l = 0; l < w_.size(); ++l) {
    Eigen::MatrixXf y = (w_[l] * acts_.back()).colwise() + b_[l].col(0);
    if (l + 1 < w_.size()) y = y.cwiseMax(0.0f);
    acts_.push_back(std::move(y));
  }
  return acts_.back();
}

std::vector<Eigen::MatrixXf> Mlp::Backward(const Eigen::MatrixXf& dout) {
  std::vector<Eigen::MatrixXf> grads(2 * w_.size());
  Eigen::MatrixXf d = dout;
  for (int l = static_cast<int>(w_.size()) - 1; l >= 0; --l) {
    if (l + 1 < static_cast<int>(w_.size())) {
      d = d.cwiseProduct((acts_[l + 1].array() > 0).cast<float>().matrix());
    }
    grads[2 * l] = d * acts_[l].transpose();
    grads[2 * l + 1] = d.rowwise().sum();
    d = w_[l].transpose() * d;
  }
  return grads;
}

QNetworkWeights Mlp::ToWeights(PolicyInput input) const {
  QNetworkWeights q;
  q.input = input;
  for (size_t l = 0; l < w_.size(); ++l) {
    DenseLayer d;
    d.weight = w_[l];
    d.bias = b_[l].col(0);
    d.activation = l + 1 < w_.size() ? Activation::kRelu : Activation::kLinear;
    q.layers.push_back(std::move(d));
  }
  return q;
}

Lstm::Lstm(int input, int hidden, int layers, int outputs, uint64_t seed)
    : in_(input), hid_(hidden), layers_(layers), out_(outputs) {
  std::mt19937_64 rng(seed);
  const float s = 1.0f / std::sqrt(static_cast<float>(hidden));
  for (int l = 0; l < layers; ++l) {
    wih_.push_back(RandMat(4 * hidden, l == 0 ? input : hidden, s, rng));
    whh_.push_back(RandMat(4 * hidden, hidden, s, rng));
    Eigen::MatrixXf b = Eigen::MatrixXf::Zero(4 * hidden, 1);
    b.block(hidden, 0, hidden, 1).setOnes();  // forget-gate bias 1: remember by default
    b_.push_back(b);
  }
  wo_ = RandMat(outputs, hidden, s, rng);
  bo_ = Eigen::MatrixXf::Zero(outputs, 1);
  for (int l = 0; l < layers; ++l) {
    params_.tensors.push_back(&wih_[l]);
    params_.tensors.push_back(&whh_[l]);
    params_.tensors.push_back(&b_[l]);
  }
  params_.tensors.push_back(&wo_);
  params_.tensors.push_back(&bo_);
}

double Lstm::Loss(const std::vector<Eigen::MatrixXf>& x,
                  const std::vector<std::vector<int>>& labels,
                  std::vector<Eigen::MatrixXf>* grads) {
  std::vector<Eigen::MatrixXf> y;
  for (const auto& step : labels) {
    Eigen::MatrixXf m = Eigen::MatrixXf::Zero(out_, static_cast<int>(step.size()));
    for (size_t b = 0; b < step.size(); ++b)
      if (step[b] >= 0) m(step[b], static_cast<int>(b)) = 1.0f;
    y.push_back(std::move(m));
  }
  return Loss(x, y, grads);
}

double Lstm::Loss(const std::vector<Eigen::MatrixXf>& x,
                  const std::vector<Eigen::MatrixXf>& targets,
                  std::vector<Eigen::MatrixXf>* grads) {
  const int T = static_cast<int>(x.size());
  const int B = static_cast<int>(x[0].cols());
  const int H = hid_;
  // Caches [layer][t].
  std::vector<std::vector<Eigen::MatrixXf>> in(layers_), gi(layers_), gf(layers_), gg(layers_),
      go(layers_), c(layers_), h(layers_);
  for (int l = 0; l < layers_; ++l) {
    for (auto* v : {&in[l], &gi[l], &gf[l], &gg[l], &go[l], &c[l], &h[l]}) v->resize(T);
  }
  std::vector<Eigen::MatrixXf> probs(T);
  double loss = 0;
  int count = 0;
  for (int t = 0; t < T; ++t) {
    for (int l = 0; l < layers_; ++l) {
      in[l][t] = l == 0 ? x[t] : h[l - 1][t];
      Eigen::MatrixXf z = (wih_[l] * in[l][t]).colwise() + b_[l].col(0);
      if (t > 0) z += whh_[l] * h[l][t - 1];
      gi[l][t] = Sigmoid(z.topRows(H));
      gf[l][t] = Sigmoid(z.middleRows(H, H));
      gg[l][t] = z.middleRows(2 * H, H).array().tanh().matrix();
      go[l][t] = Sigmoid(z.bottomRows(H));
      c[l][t] = gi[l][t].cwiseProduct(gg[l][t]);
      if (t > 0) c[l][t] += gf[l][t].cwiseProduct(c[l][t - 1]);
      h[l][t] = go[l][t].cwiseProduct(c[l][t].array().tanh().matrix());
    }
    Eigen::MatrixXf logits = (wo_ * h[layers_ - 1][t]).colwise() + bo_.col(0);
    for (int b = 0; b < B; ++b) {
      logits.col(b).array() -= logits.col(b).maxCoeff();
      logits.col(b) = logits.col(b).array().exp();
      logits.col(b) /= logits.col(b).sum();
      if (targets[t].col(b).sum() <= 0) continue;
      for (int a = 0; a < out_; ++a) {
        const float y = targets[t](a, b);
        if (y > 0) loss -= y * std::log(std::max(logits(a, b), 1e-30f));
      }
      ++count;
    }
    probs[t] = std::move(logits);
  }
  if (count == 0) count = 1;
  if (grads == nullptr) return loss / count;

  std::vector<Eigen::MatrixXf> gw_ih(layers_), gw_hh(layers_), gb(layers_);
  for (int l = 0; l < layers_; ++l) {
    gw_ih[l] = Eigen::MatrixXf::Zero(wih_[l].rows(), wih_[l].cols());
    gw_hh[l] = Eigen::MatrixXf::Zero(whh_[l].rows(), whh_[l].cols());
    gb[l] = Eigen::MatrixXf::Zero(4 * H, 1);
  }
  Eigen::MatrixXf gwo = Eigen::MatrixXf::Zero(out_, H), gbo = Eigen::MatrixXf::Zero(out_, 1);
  std::vector<Eigen::MatrixXf> dh_next(layers_, Eigen::MatrixXf::Zero(H, B)),
      dc_next(layers_, Eigen::MatrixXf::Zero(H, B));
  for (int t = T - 1; t >= 0; --t) {
    Eigen::MatrixXf dlog = probs[t];
    for (int b = 0; b < B; ++b) {
      // d/dlogits of -sum_a y_a log p_a = p * sum(y) - y.
      const float total = targets[t].col(b).sum();
      if (total > 0) {
        dlog.col(b) = dlog.col(b) * total - targets[t].col(b);
      } else {
        dlog.col(b).setZero();
      }
    }
    dlog /= static_cast<float>(count);
    gwo += dlog * h[layers_ - 1][t].transpose();
    gbo += dlog.rowwise().sum();
    Eigen::MatrixXf dh_above = wo_.transpose() * dlog;  // into the top layer's h
    for (int l = layers_ - 1; l >= 0; --l) {
      const Eigen::MatrixXf dh = dh_above + dh_next[l];
      const Eigen::MatrixXf tc = c[l][t].array().tanh().matrix();
      Eigen::MatrixXf dc = dc_next[l] + dh.cwiseProduct(go[l][t]).cwiseProduct(
                                            (1.0f - tc.array().square()).matrix());
      Eigen::MatrixXf dz(4 * H, B);
      dz.topRows(H) = dc.cwiseProduct(gg[l][t]).cwiseProduct(
          (gi[l][t].array() * (1 - gi[l][t].array())).matrix());
      if (t > 0) {
        dz.middleRows(H, H) =
            dc.cwiseProduct(c[l][t - 1])
                .cwiseProduct((gf[l][t].array() * (1 - gf[l][t].array())).matrix());
      } else {
        dz.middleRows(H, H).setZero();
      }
      dz.middleRows(2 * H, H) =
          dc.cwiseProduct(gi[l][t]).cwiseProduct((1.0f - gg[l][t].array().square()).matrix());
      dz.bottomRows(H) =
          dh.cwiseProduct(tc).cwiseProduct((go[l][t].array() * (1 - go[l][t].array())).matrix());
      gw_ih[l] += dz * in[l][t].transpose();
      gb[l] += dz.rowwise().sum();
      if (t > 0) {
        gw_hh[l] += dz * h[l][t - 1].transpose();
        dh_next[l] = whh_[l].transpose() * dz;
        dc_next[l] = dc.cwiseProduct(gf[l][t]);
      }
      dh_above = wih_[l].transpose() * dz;  // into the layer below's h
    }
  }
  grads->clear();
  for (int l = 0; l < layers_; ++l) {
    grads->push_back(std::move(gw_ih[l]));
    grads->push_back(std::move(gw_hh[l]));
    grads->push_back(std::move(gb[l]));
  }
  grads->push_back(std::move(gwo));
  grads->push_back(std::move(gbo));
  return loss / count;
}

LstmWeights Lstm::ToWeights(PolicyInput input) const {
  LstmWeights w;
  w.input = input;
  w.hidden = hid_;
  for (int l = 0; l < layers_; ++l) {
    LstmWeights::Layer layer;
    layer.w_ih = wih_[l];
    layer.w_hh = whh_[l];
    layer.bias = b_[l].col(0);
    w.layers.push_back(std::move(layer));
  }
  w.readout.weight = wo_;
  w.readout.bias = bo_.col(0);
  w.readout.activation = Activation::kSoftmax;
  return w;
}

}  // namespace rubi::aor::learn
