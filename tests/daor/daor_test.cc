// DAOR (models/daor, libtorch) against the serving side (models/aor, rubid):
// a 4-object procedural dataset (rendered here, no ../shared needed) trained
// for a few iterations, exported, then
//   - the libtorch network and rubid's Eigen CNN give the same belief on
//     every test image;
//   - the Dirichlet state (eq. 5.9) and the Q-values agree step by step;
//   - an episode through a real rubid (StartEpisode / Observe with images,
//     policy daor, Dirichlet update) gives libtorch's posterior and action;
//   - rubid refuses an incomplete DAOR directory, one from another label set
//     and one whose network does not match its declared input, naming file
//     and key;
//   - a dataset too small for the CNN is refused before training starts;
//   - TrainAndEvaluateDaor (rubi-train-daor's and `rubi-train all`'s seed
//     run) writes a model rubid loads and reports its rows for both arms.
#include "models/daor/daor.h"

#include <fstream>
#include <iterator>
#include <map>
#include <utility>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "models/aor/belief.h"
#include "models/aor/nn.h"
#include "models/aor_learn/observation.h"
#include "models/aor_learn/procedural.h"
#include "models/daor/daor_run.h"
#include "nlohmann/json.hpp"
#include "tests/server/rubid_test_util.h"

namespace rubi::testing {
namespace {

using ::testing::HasSubstr;
namespace learn = aor::learn;
namespace daor = aor::daor;

std::string ReadBytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

class DaorTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    tmp_ = new fs::path(MakeTempDir("daor_test_"));
    learn::ProceduralOptions po;
    po.out_dir = *tmp_ / "dataset";
    po.num_objects = 4;
    po.family_size = 1;
    po.train_grasps = 2;
    po.test_grasps = 1;
    po.frames = 12;
    po.image_size = 64;
    auto ds = learn::BuildProceduralDataset(po);
    ASSERT_TRUE(ds.ok()) << ds.status();
    dataset_ = new learn::TrackDataset(*std::move(ds));
    options_ = new daor::DaorOptions();
    options_->crop = 32;
    options_->warmup_epochs = 3;
    options_->iterations = 12;
    options_->episodes = 8;
    options_->episode_actions = 3;
    options_->name = "daor4";
    auto t = daor::TrainDaor(*dataset_, *options_);
    ASSERT_TRUE(t.ok()) << t.status();
    trained_ = new daor::DaorTrained(*std::move(t));
    trained_->net->eval();
    model_dir_ = new fs::path(*tmp_ / "daor4");
    absl::Status st = daor::SaveDaorModelDir(*trained_, *model_dir_, "# daor4 (test)\n");
    ASSERT_TRUE(st.ok()) << st;
  }
  static void TearDownTestSuite() {
    if (tmp_ != nullptr) {
      std::error_code ec;
      fs::remove_all(*tmp_, ec);
    }
    delete trained_;
    delete dataset_;
    delete options_;
    delete model_dir_;
    delete tmp_;
    trained_ = nullptr;
    dataset_ = nullptr;
    options_ = nullptr;
    model_dir_ = tmp_ = nullptr;
  }
  void SetUp() override { ASSERT_NE(trained_, nullptr) << "fixture training failed"; }

  // libtorch's belief for one frame.
  static torch::Tensor TorchBelief(const learn::ImageFrame& f) {
    auto img = learn::LoadFrameImage(*dataset_, f);
    EXPECT_TRUE(img.ok()) << img.status();
    auto x = learn::CnnCrop(*img, f.bbox, trained_->cnn.input);
    EXPECT_TRUE(x.ok()) << x.status();
    torch::NoGradGuard ng;
    const torch::Tensor t =
        torch::from_blob(x->data(), {1, 1, options_->crop, options_->crop}, torch::kFloat32)
            .clone();
    return torch::softmax(trained_->net->Logits(t), 1);
  }

  static std::vector<const learn::ImageTrack*> TestTracks() {
    std::vector<const learn::ImageTrack*> out;
    for (const auto& t : dataset_->tracks) {
      if (t.split == learn::Split::kTest) out.push_back(&t);
    }
    return out;
  }

  // A copy of the trained model directory to break.
  static fs::path CopyModel(const std::string& name) {
    const fs::path dst = *tmp_ / name;
    fs::remove_all(dst);
    fs::copy(*model_dir_, dst, fs::copy_options::recursive);
    nlohmann::json m;
    {
      std::ifstream in(dst / "manifest.json");
      m = nlohmann::json::parse(in);
    }
    m["name"] = name;
    std::ofstream(dst / "manifest.json") << m.dump(2);
    return dst;
  }

  static fs::path* tmp_;
  static fs::path* model_dir_;
  static learn::TrackDataset* dataset_;
  static daor::DaorOptions* options_;
  static daor::DaorTrained* trained_;
};

fs::path* DaorTest::tmp_ = nullptr;
fs::path* DaorTest::model_dir_ = nullptr;
learn::TrackDataset* DaorTest::dataset_ = nullptr;
daor::DaorOptions* DaorTest::options_ = nullptr;
daor::DaorTrained* DaorTest::trained_ = nullptr;

TEST_F(DaorTest, TrainingAndServingBeliefsAgreeOnEveryTestImage) {
  auto rt = learn::ObservationModelRuntime::Create(*model_dir_);
  ASSERT_TRUE(rt.ok()) << rt.status();
  ASSERT_NE((*rt)->cnn(), nullptr);
  double worst = 0;
  int frames = 0, same_top = 0;
  for (const learn::ImageTrack* t : TestTracks()) {
    for (const auto& f : t->frames) {
      const torch::Tensor want = TorchBelief(f);
      auto img = learn::LoadFrameImage(*dataset_, f);
      ASSERT_TRUE(img.ok());
      auto got = (*rt)->BeliefFromImage(*img, f.bbox);
      ASSERT_TRUE(got.ok()) << got.status();
      ASSERT_EQ(got->size(), 4u);
      int top = 0;
      for (int c = 0; c < 4; ++c) {
        worst =
            std::max(worst, std::abs(static_cast<double>((*got)[c]) - want[0][c].item<double>()));
        if ((*got)[c] > (*got)[top]) top = c;
      }
      same_top += top == want.argmax(1).item<int64_t>();
      ++frames;
    }
  }
  std::printf("%d test images: max |belief difference| %.2e\n", frames, worst);
  EXPECT_EQ(frames, 4 * 2 * 12);
  EXPECT_LT(worst, 1e-5);
  EXPECT_EQ(same_top, frames);
}

TEST_F(DaorTest, DirichletStateAndQValuesAgreeStepByStep) {
  auto model = aor::LoadObjectModel(*model_dir_);
  ASSERT_TRUE(model.ok()) << model.status();
  const aor::LearnedPolicy& policy = (*model)->learned_policies.at("daor");
  ASSERT_EQ(policy.qnet->input, aor::PolicyInput::kDirichletState);
  const learn::ImageTrack& track = *TestTracks()[0];
  auto serving = aor::MakeDirichletBelief(*(*model)->dirichlet);
  const int C = 4, S = static_cast<int>((*model)->actions.size()) + 1;
  torch::NoGradGuard ng;
  torch::Tensor log_l = torch::zeros({1, C, S}, torch::kFloat64);
  const std::vector<std::pair<size_t, int>> steps = {{0, 0}, {3, 5}, {7, 10}, {2, 1}, {3, 5}};
  for (auto [frame, slot] : steps) {
    const torch::Tensor b = TorchBelief(track.frames[frame]);
    log_l = trained_->net->DirichletUpdate(log_l, b, torch::tensor({int64_t{slot}}));
    const torch::Tensor state = daor::DaorNetImpl::State(log_l, b);
    const torch::Tensor q = trained_->net->Q(state);
    std::vector<float> view(b.data_ptr<float>(), b.data_ptr<float>() + C);
    serving->Update(view, slot);
    std::span<const float> features = serving->PolicyFeatures(aor::PolicyInput::kDirichletState);
    ASSERT_EQ(static_cast<int64_t>(features.size()), state.size(1));
    for (int i = 0; i < state.size(1); ++i) {
      EXPECT_NEAR(features[i], state[0][i].item<float>(), 2e-5) << "state entry " << i;
    }
    const Eigen::VectorXf served = aor::QNetworkForward(*policy.qnet, features);
    ASSERT_EQ(served.size(), S - 1);
    for (int a = 0; a < S - 1; ++a) {
      EXPECT_NEAR(served[a], q[0][a].item<float>(), 1e-4 * (1 + std::abs(served[a])))
          << "Q of action " << a;
    }
    const torch::Tensor post = torch::softmax(log_l.sum(2), 1);
    for (int c = 0; c < C; ++c) {
      EXPECT_NEAR(serving->Posterior()[c], post[0][c].item<double>(), 1e-5);
    }
  }
}

TEST_F(DaorTest, EpisodeThroughRubidWithImagesFollowsTheTrainedNetwork) {
  auto model = aor::LoadObjectModel(*model_dir_);
  ASSERT_TRUE(model.ok()) << model.status();
  RubidProcess rubid;
  ASSERT_NO_FATAL_FAILURE(rubid.Start({"--model-dir", model_dir_->string()}));
  auto stub = MakeStub(rubid.port());
  const learn::ImageTrack& track = *TestTracks()[1];
  const aor::AngleRange& range = (*model)->arm_range[static_cast<int>(track.arm)];
  size_t frame = 4;
  grpc::ClientContext sctx;
  SetDeadline(&sctx);
  v1::StartEpisodeRequest sreq;
  sreq.set_model("daor4");
  sreq.set_arm(track.arm == aor::Arm::kLeft ? v1::ARM_LEFT : v1::ARM_RIGHT);
  sreq.set_policy("daor");
  sreq.set_belief_update(v1::BELIEF_UPDATE_DIRICHLET);
  sreq.set_max_steps(4);
  sreq.set_initial_wrist_angle(track.frames[frame].angle);
  v1::StartEpisodeResponse sresp;
  grpc::Status gs = stub->StartEpisode(&sctx, sreq, &sresp);
  ASSERT_TRUE(gs.ok()) << gs.error_message();

  torch::NoGradGuard ng;
  const int C = 4, A = static_cast<int>((*model)->actions.size());
  torch::Tensor log_l = torch::zeros({1, C, A + 1}, torch::kFloat64);
  int64_t slot = 0;
  std::vector<double> visited;
  for (int step = 0; step < 4; ++step) {
    const learn::ImageFrame& f = track.frames[frame];
    v1::ObserveRequest req;
    req.set_episode_id(sresp.episode_id());
    req.set_wrist_angle(f.angle);
    req.set_include_posterior(true);
    req.mutable_image()->mutable_image()->set_encoded(ReadBytes(dataset_->ImagePath(f)));
    ASSERT_TRUE(f.bbox.has_value());
    req.mutable_image()->mutable_bbox()->set_x(static_cast<float>(f.bbox->x));
    req.mutable_image()->mutable_bbox()->set_y(static_cast<float>(f.bbox->y));
    req.mutable_image()->mutable_bbox()->set_width(static_cast<float>(f.bbox->width));
    req.mutable_image()->mutable_bbox()->set_height(static_cast<float>(f.bbox->height));
    grpc::ClientContext ctx;
    SetDeadline(&ctx);
    v1::ObserveResponse resp;
    gs = stub->Observe(&ctx, req, &resp);
    ASSERT_TRUE(gs.ok()) << gs.error_message();

    // libtorch's view of the same step.
    const torch::Tensor b = TorchBelief(f);
    log_l = trained_->net->DirichletUpdate(log_l, b, torch::tensor({slot}));
    const torch::Tensor post = torch::softmax(log_l.sum(2), 1);
    ASSERT_EQ(resp.posterior_size(), C);
    for (int c = 0; c < C; ++c) {
      EXPECT_NEAR(resp.posterior(c), post[0][c].item<float>(), 1e-4) << "step " << step;
    }
    EXPECT_EQ(resp.predicted_label_index(), post.argmax(1).item<int64_t>());
    visited.push_back(f.angle);
    if (step == 3) {
      EXPECT_TRUE(resp.done());
      break;
    }
    ASSERT_FALSE(resp.done());
    const torch::Tensor q = trained_->net->Q(daor::DaorNetImpl::State(log_l, b));
    int best = -1;
    for (int a = 0; a < A; ++a) {
      const double target = (*model)->actions.TargetAngle(a, f.angle, range);
      bool ok = true;
      for (double v : visited) ok &= std::abs(target - v) > (*model)->angle_tolerance;
      if (ok && (best < 0 || q[0][a].item<float>() > q[0][best].item<float>())) best = a;
    }
    ASSERT_GE(best, 0);
    const double want_target = (*model)->actions.TargetAngle(best, f.angle, range);
    EXPECT_NEAR(resp.next_action().target_angle(), want_target, 1e-6) << "step " << step;
    frame = track.NearestFrame(resp.next_action().target_angle());
    // rubid files the view under the action that explains the move made.
    slot = static_cast<int64_t>(
               (*model)->actions.NearestAction(f.angle, track.frames[frame].angle, range)) +
           1;
  }
}

// Starts rubid on `dir` and expects it to refuse, with `needles` in its error.
void ExpectRefused(const fs::path& dir, const std::vector<std::string>& needles) {
  RubidProcess rubid;
  rubid.Spawn({"--listen", "127.0.0.1:0", "--metrics-listen", "", "--store",
               ":memory:", "--model-dir", dir.string()});
  auto status = rubid.WaitExit(std::chrono::seconds(20));
  ASSERT_TRUE(status.has_value()) << "rubid kept running on " << dir;
  ASSERT_TRUE(WIFEXITED(*status));
  EXPECT_EQ(WEXITSTATUS(*status), 1);
  const std::string err = rubid.Stderr();
  for (const auto& n : needles) EXPECT_THAT(err, HasSubstr(n)) << dir;
}

TEST_F(DaorTest, RubidRefusesAnIncompleteDaorDirectory) {
  fs::path d = CopyModel("no_cnn_weight");
  fs::remove(d / "obs_cnn_l4_weight.npy");
  ExpectRefused(
      d, {"observation_classifier.json", "network.layers[4].weight", "obs_cnn_l4_weight.npy"});
  d = CopyModel("no_alpha");
  fs::remove(d / "dirichlet_alpha.npy");
  ExpectRefused(d, {"dirichlet_alpha.npy"});
  d = CopyModel("no_policy_layer");
  fs::remove(d / "policy_daor_layer1_weight.npy");
  ExpectRefused(d, {"policy_daor_layer1_weight.npy"});
}

TEST_F(DaorTest, RubidRefusesADaorDirectoryFromAnotherLabelSet) {
  const fs::path d = CopyModel("other_labels");
  nlohmann::json j;
  {
    std::ifstream in(d / "observation_classifier.json");
    j = nlohmann::json::parse(in);
  }
  j["labels"] = {"cup", "duck", "frog", "ball"};
  std::ofstream(d / "observation_classifier.json") << j.dump(2);
  ExpectRefused(d, {"observation_classifier.json labels [cup, duck, frog, ball] differ"});
}

TEST_F(DaorTest, RubidRefusesANetworkThatDoesNotMatchItsDeclaredInput) {
  const fs::path d = CopyModel("wrong_input");
  nlohmann::json j;
  {
    std::ifstream in(d / "observation_classifier.json");
    j = nlohmann::json::parse(in);
  }
  j["network"]["input"]["width"] = 48;  // the dense layer was trained on 32 x 32 crops
  std::ofstream(d / "observation_classifier.json") << j.dump(2);
  ExpectRefused(d, {"observation_classifier.json: key 'network.layers[6].weight'",
                    "does not match its declared input"});
}

TEST_F(DaorTest, DatasetTooSmallForTheCnnIsRefusedBeforeTraining) {
  learn::TrackDataset small = *dataset_;
  // Label 2 keeps one training track of 5 frames.
  bool kept = false;
  std::vector<learn::ImageTrack> tracks;
  for (auto t : small.tracks) {
    if (t.label == 2 && t.split == learn::Split::kTrain) {
      if (kept) continue;
      kept = true;
      t.frames.resize(5);
    }
    tracks.push_back(std::move(t));
  }
  small.tracks = std::move(tracks);
  int progress_calls = 0;
  auto t = daor::TrainDaor(small, *options_, [&](const std::string&) { ++progress_calls; });
  ASSERT_FALSE(t.ok());
  EXPECT_EQ(t.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(t.status().message(), HasSubstr("too small for the DAOR CNN"));
  EXPECT_THAT(t.status().message(),
              HasSubstr("label '" + small.labels[2] + "' has 5 training frames"));
  EXPECT_THAT(t.status().message(), HasSubstr("at least 16"));
  EXPECT_EQ(progress_calls, 0) << "training started before the check";

  daor::DaorOptions o = *options_;
  o.crop = 8;
  EXPECT_EQ(daor::TrainDaor(*dataset_, o).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST_F(DaorTest, TrainAndEvaluateWritesTheModelAndReportsEveryRowForBothArms) {
  daor::DaorOptions o = *options_;
  o.warmup_epochs = 1;
  o.iterations = 2;
  o.seed = 2;
  daor::DaorEvalOptions e;
  e.max_actions = 3;
  e.eval_seeds = 2;
  e.steps = 6;
  std::vector<std::string> log;
  const fs::path dir = *tmp_ / "runs" / "daor4-s2";
  auto run = daor::TrainAndEvaluateDaor(*dataset_, o, dir, e,
                                        [&](const std::string& s) { log.push_back(s); });
  ASSERT_TRUE(run.ok()) << run.status();
  // The directory is what rubid serves.
  auto model = aor::LoadObjectModel(dir);
  ASSERT_TRUE(model.ok()) << model.status();
  EXPECT_EQ((*model)->default_policy, "daor");
  EXPECT_TRUE(fs::exists(dir / "observation_classifier.json"));
  EXPECT_THAT(ReadBytes(dir / "MODEL_CARD.md"), HasSubstr("seed 2"));
  const std::vector<std::string> names = {daor::kDaorRow, daor::kDaorRandomDirichletRow,
                                          daor::kDaorRandomNbRow, daor::kDaorSequentialNbRow};
  ASSERT_EQ(run->results.size(), 2 * names.size());
  for (size_t i = 0; i < run->results.size(); ++i) {
    const learn::EvalResult& r = run->results[i];
    EXPECT_EQ(r.name, names[i % names.size()]);
    EXPECT_EQ(r.arm, static_cast<int>(i / names.size()));
    EXPECT_EQ(r.mean.size(), 4u);  // 0..3 actions
    EXPECT_TRUE(r.learned) << r.name;
  }
  // The first view is the same CNN belief under the same fusion.
  EXPECT_DOUBLE_EQ(run->results[0].mean[0], run->results[1].mean[0]);
  EXPECT_DOUBLE_EQ(run->results[2].mean[0], run->results[3].mean[0]);
  ASSERT_EQ(run->steps.size(), 2u);
  for (int arm = 0; arm < 2; ++arm) {
    EXPECT_EQ(run->steps[arm].name, daor::kDaorRevisitsRow);
    EXPECT_EQ(run->steps[arm].arm, arm);
    EXPECT_EQ(run->steps[arm].mean.size(), 7u);  // 0..6 actions
    EXPECT_DOUBLE_EQ(run->steps[arm].mean[0], run->results[arm * names.size()].mean[0]);
  }
  EXPECT_GT(run->train_seconds, 0);
  EXPECT_THAT(run->timing, HasSubstr("seed 2: training"));
  EXPECT_THAT(log.back(), HasSubstr("daor: seed 2: trained"));

  // Bad evaluation options are refused before anything trains.
  log.clear();
  e.max_actions = 0;
  auto bad = daor::TrainAndEvaluateDaor(*dataset_, o, *tmp_ / "runs" / "bad", e,
                                        [&](const std::string& s) { log.push_back(s); });
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_TRUE(log.empty());
  EXPECT_FALSE(fs::exists(*tmp_ / "runs" / "bad"));
}

TEST_F(DaorTest, ValidationSplitHoldsOutTheLastTrainingGraspAndDropsTheTestTracks) {
  auto v = daor::DaorValidationSplit(*dataset_);
  ASSERT_TRUE(v.ok()) << v.status();
  std::map<std::pair<int, int>, std::pair<int, int>> counts;  // (label, arm) -> (train, val)
  for (const auto& t : v->tracks) {
    auto& c = counts[{t.label, static_cast<int>(t.arm)}];
    (t.split == learn::Split::kTrain ? c.first : c.second) += 1;
    bool was_training = false;
    for (const auto& orig : dataset_->tracks)
      if (orig.id == t.id) was_training = orig.split == learn::Split::kTrain;
    EXPECT_TRUE(was_training) << t.id << " is not one of the dataset's training tracks";
  }
  ASSERT_EQ(counts.size(), 8u);  // 4 objects x 2 arms
  for (const auto& [key, c] : counts) {
    EXPECT_EQ(c.first, 1) << "label " << key.first << " arm " << key.second;
    EXPECT_EQ(c.second, 1) << "label " << key.first << " arm " << key.second;
  }
  // One training grasp per (object, arm) leaves nothing to hold out.
  auto again = daor::DaorValidationSplit(*v);
  ASSERT_FALSE(again.ok());
  EXPECT_EQ(again.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(again.status().message(), HasSubstr("1 training grasp(s)"));

  daor::DaorOptions o = *options_;
  o.td_into_cnn = 1.5;
  EXPECT_EQ(daor::TrainDaor(*dataset_, o).status().code(), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace rubi::testing
