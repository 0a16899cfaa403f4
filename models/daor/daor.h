// DAOR (dissertation chapter 5): deep active object recognition trained for
// joint label and action prediction, on libtorch (Debian's libtorch-dev, C++
// PyTorch 1.13, CPU). Optional: models/daor builds only when CMake finds
// Torch; rubid never links it - it serves the exported model with the Eigen
// code in models/aor (cnn.h, nn.h, belief.h).
//
// The network (table 5.3, scaled to COIL-20 crops and two CPU cores):
//   image crop [1, crop, crop] (CnnCrop, models/aor_learn/observation.h)
//   -> Conv1 5x5/2 8 + ReLU + pool 2 -> Conv2 3x3 16 + ReLU + pool 2
//   -> Conv3 3x3 32 + ReLU + pool 2 -> dense 64 + ReLU -> dense C  = logits;
//   view belief B = softmax(logits)                      (eq. 5.1's B_ij)
//   Dirichlet belief update layer: L[o][s] += log Dir(B; alpha[s][o]) for the
//   slot s of the view (0 = first view, a + 1 = after action a) (eq. 5.5-5.8)
//   state = [softmax over all (o, s) of L, B]             (eq. 5.9)
//   -> dense 128 + ReLU -> dense 64 + ReLU -> dense A     = Q(s, a)
// Cost (eq. 5.10): cross entropy of every observed view (5.1) + the squared
// TD error of every transition (5.3, reward +1 / -1 when the fused label is
// right / wrong, eq. 5.12); with DaorOptions::td_into_cnn 1 the TD error
// reaches the convolutions through B as eq. 5.10 says; the default (0, chosen
// on held-out grasps) trains the CNN on the cross entropy only.
// alpha is learnt in the same session by gradient descent on the negative
// Dirichlet log-likelihood of the observed beliefs (eq. 5.11), initialised by
// a maximum-likelihood fit after a short classification warm-up.
// Interaction sequences are simulated GERMS-style on the training tracks (the
// frame nearest the target angle), epsilon-greedy (epsilon 0.9 -> 0.1), with
// the non-repeated-visits mask rubid applies (chapter 5.5.6).
//
// Errors: CheckDaorDataset / TrainDaor refuse (FailedPrecondition, before any
// training) a dataset too small for the CNN, naming the label and the count;
// images that do not load come back with the image file named.
#ifndef RUBI_MODELS_DAOR_DAOR_H_
#define RUBI_MODELS_DAOR_DAOR_H_

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "models/aor/cnn.h"
#include "models/aor/object_model.h"
#include "models/aor_learn/dataset.h"
#include "models/aor_learn/learners.h"
#include "models/daor/daor_options.h"

// libtorch's headers are not -Wextra clean; they are system headers here.
#include <torch/torch.h>

namespace rubi::aor::daor {

struct DaorNetImpl : torch::nn::Module {
  DaorNetImpl(int crop, int num_labels, int num_actions);
  torch::Tensor Logits(const torch::Tensor& x);  // [N, 1, crop, crop] -> [N, C]
  // Dirichlet belief update layer: log_l [N, C, S] (float64) plus the views'
  // beliefs [N, C] taken in slots [N] (int64; the slot of a move is the
  // action nearest to it, ActionSet::NearestAction, as in rubid's Episode);
  // alpha is read without gradient (it learns from eq. 5.11 only). Returns
  // the new log_l.
  torch::Tensor DirichletUpdate(const torch::Tensor& log_l, const torch::Tensor& belief,
                                const torch::Tensor& slots) const;
  // eq. 5.9: [softmax(log_l flattened object-major), belief] -> [N, C*S + C].
  static torch::Tensor State(const torch::Tensor& log_l, const torch::Tensor& belief);
  torch::Tensor Q(const torch::Tensor& state);  // [N, A]
  // Negative mean log Dir(belief; alpha[slot][label]) (eq. 5.11's objective).
  torch::Tensor DirichletNll(const torch::Tensor& belief, const torch::Tensor& slots,
                             const torch::Tensor& labels) const;

  static constexpr int kPadding[3] = {2, 1, 1};  // conv1..3
  int crop, num_labels, num_actions;
  torch::nn::Conv2d conv1{nullptr}, conv2{nullptr}, conv3{nullptr};
  torch::nn::Linear fc1{nullptr}, fc2{nullptr}, q1{nullptr}, q2{nullptr}, q3{nullptr};
  torch::Tensor log_alpha;  // [S, C, C]
};
TORCH_MODULE(DaorNet);

struct DaorTrained {
  DaorNet net{nullptr};
  ObjectModel model;  // labels, relative actions, ranges, Dirichlet alpha, policy "daor"
  ConvNet cnn;        // the observation network as rubid runs it
  double warmup_seconds = 0, joint_seconds = 0;
  double train_accuracy = 0;   // single-view, training frames, after training
  std::vector<double> losses;  // per joint iteration: CE + TD (for the card)
};

// Trains on the dataset's training tracks. Everything runs on
// torch::set_num_threads(o.threads).
absl::StatusOr<DaorTrained> TrainDaor(const learn::TrackDataset& ds, const DaorOptions& o,
                                      const learn::Progress& progress = {});

// The trained network as the serving core's data: the CNN's layers and, in
// `model`, the Q-network (input dirichlet_state) and alpha.
ConvNet ExportConvNet(DaorNetImpl& net);
QNetworkWeights ExportQNetwork(DaorNetImpl& net);
DirichletParams ExportDirichlet(const DaorNetImpl& net);

// A model directory rubid serves (manifest.json + policy and alpha arrays,
// observation_classifier.json with the CNN, MODEL_CARD.md), written to a
// staging sibling and renamed into place.
absl::Status SaveDaorModelDir(const DaorTrained& t, const std::filesystem::path& dir,
                              const std::string& card);

}  // namespace rubi::aor::daor

#endif  // RUBI_MODELS_DAOR_DAOR_H_
