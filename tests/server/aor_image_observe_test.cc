// Observe with images against a real rubid: a 4-object COIL-20 model trained
// in the fixture through the rubi_aor_learn API (the same steps as
// `rubi-train train`, with small settings), served next to a belief-only
// model. Checks that an image episode reaches the right labels, that the image
// path gives exactly the posterior the belief path gives for the runtime's own
// beliefs, GetModelInfo's accepts_images, and every bad input. Skipped when
// ../shared (COIL-20) is absent.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iterator>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "models/aor_learn/coil.h"
#include "models/aor_learn/observation.h"
#include "models/aor_learn/pipeline.h"
#include "opencv2/imgcodecs.hpp"
#include "tests/server/rubid_test_util.h"

namespace rubi::testing {
namespace {

using ::testing::HasSubstr;
namespace learn = aor::learn;

const fs::path kCoil = fs::path(RUBI_SHARED_DIR) / "data" / "objects" / "coil20";

std::string ReadBytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

class AorImageTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    if (!fs::exists(kCoil)) return;
    tmp_ = new fs::path(MakeTempDir("aor_image_"));
    learn::CoilOptions co;
    co.coil_dir = kCoil;
    co.out_dir = *tmp_ / "dataset";
    co.num_objects = 4;
    // 36 frames per track, each object's whole training half seen by both
    // grasps: a classifier this small (2 grasps) is then good enough for the
    // fusion checks below, which are about the server path, not the benchmark.
    co.split = learn::CoilSplit::kAngularRange;
    co.train_grasps = 2;
    co.test_grasps = 1;
    auto ds = learn::BuildCoilDataset(co);
    ASSERT_TRUE(ds.ok()) << ds.status();
    dataset_ = new learn::TrackDataset(*std::move(ds));
    auto feats = learn::ComputeFeatures(*dataset_);
    ASSERT_TRUE(feats.ok()) << feats.status();
    learn::ObservationFitOptions fo;
    fo.pca_components = 20;
    learn::ObservationFit fit = learn::FitObservation(*dataset_, *feats, nullptr, {}, fo);
    std::printf("fixture classifier: out-of-fold accuracy %.3f, test accuracy %.3f\n",
                fit.oof_accuracy, fit.test_accuracy);
    learn::ModelBuildOptions mo;
    mo.name = "coil4";
    aor::ObjectModel model = learn::BuildObjectModel(*dataset_, fit.train, mo);
    model_dir_ = new fs::path(*tmp_ / "coil4");
    absl::Status st = learn::SaveModelDir(model, fit.classifier, *model_dir_, "# coil4 (test)\n");
    ASSERT_TRUE(st.ok()) << st;
    auto rt = learn::ObservationModelRuntime::Create(*model_dir_);
    ASSERT_TRUE(rt.ok()) << rt.status();
    runtime_ = rt->release();
    belief_only_dir_ = new fs::path(WriteTestModel(*tmp_, "beliefonly"));
  }
  static void TearDownTestSuite() {
    if (tmp_ != nullptr) {
      std::error_code ec;
      fs::remove_all(*tmp_, ec);
    }
    delete runtime_;
    delete dataset_;
    delete model_dir_;
    delete belief_only_dir_;
    delete tmp_;
    tmp_ = model_dir_ = belief_only_dir_ = nullptr;
    runtime_ = nullptr;
    dataset_ = nullptr;
  }

  void SetUp() override {
    if (!fs::exists(kCoil)) GTEST_SKIP() << "no COIL-20 at " << kCoil << " (../shared absent)";
    ASSERT_NE(runtime_, nullptr) << "fixture training failed";
    ASSERT_NO_FATAL_FAILURE(rubid_.Start({"--model-dir", model_dir_->string(), "--model-dir",
                                          belief_only_dir_->string(), "--max-pixels", "1000000"}));
    stub_ = MakeStub(rubid_.port());
  }

  std::string Start(const std::string& model, v1::Arm arm, double angle, uint32_t max_steps,
                    const std::string& policy = "infogain") {
    grpc::ClientContext ctx;
    SetDeadline(&ctx);
    v1::StartEpisodeRequest req;
    req.set_model(model);
    req.set_arm(arm);
    req.set_policy(policy);
    req.set_max_steps(max_steps);
    req.set_seed(7);
    req.set_initial_wrist_angle(angle);
    v1::StartEpisodeResponse resp;
    grpc::Status s = stub_->StartEpisode(&ctx, req, &resp);
    EXPECT_TRUE(s.ok()) << s.error_message();
    return resp.episode_id();
  }

  grpc::Status Observe(const v1::ObserveRequest& req, v1::ObserveResponse* resp) {
    grpc::ClientContext ctx;
    SetDeadline(&ctx);
    return stub_->Observe(&ctx, req, resp);
  }

  // An image observation of `frame` of `track` (PNG bytes, the frame's box).
  v1::ObserveRequest ImageRequest(const std::string& id, const learn::ImageTrack& track,
                                  size_t frame) {
    const learn::ImageFrame& f = track.frames[frame];
    v1::ObserveRequest req;
    req.set_episode_id(id);
    req.set_wrist_angle(f.angle);
    req.set_include_posterior(true);
    req.mutable_image()->mutable_image()->set_encoded(ReadBytes(dataset_->ImagePath(f)));
    if (f.bbox) {
      v1::Box* b = req.mutable_image()->mutable_bbox();
      b->set_x(static_cast<float>(f.bbox->x));
      b->set_y(static_cast<float>(f.bbox->y));
      b->set_width(static_cast<float>(f.bbox->width));
      b->set_height(static_cast<float>(f.bbox->height));
    }
    return req;
  }

  // A valid image observation for the first test track (for bad-input cases).
  v1::ObserveRequest AnyImageRequest(const std::string& id) {
    for (const auto& t : dataset_->tracks) {
      if (t.split == learn::Split::kTest) return ImageRequest(id, t, 0);
    }
    ADD_FAILURE() << "no test track";
    return {};
  }

  static fs::path* tmp_;
  static fs::path* model_dir_;
  static fs::path* belief_only_dir_;
  static learn::TrackDataset* dataset_;
  static learn::ObservationModelRuntime* runtime_;
  RubidProcess rubid_;
  std::unique_ptr<v1::ActiveRecognition::Stub> stub_;
};

fs::path* AorImageTest::tmp_ = nullptr;
fs::path* AorImageTest::model_dir_ = nullptr;
fs::path* AorImageTest::belief_only_dir_ = nullptr;
learn::TrackDataset* AorImageTest::dataset_ = nullptr;
learn::ObservationModelRuntime* AorImageTest::runtime_ = nullptr;

TEST_F(AorImageTest, ModelInfoSaysWhichModelsAcceptImages) {
  grpc::ClientContext ctx;
  SetDeadline(&ctx);
  v1::GetModelInfoResponse resp;
  ASSERT_TRUE(stub_->GetModelInfo(&ctx, v1::GetModelInfoRequest(), &resp).ok());
  ASSERT_EQ(resp.models_size(), 2);
  EXPECT_EQ(resp.models(0).name(), "coil4");
  EXPECT_TRUE(resp.models(0).accepts_images());
  EXPECT_EQ(resp.models(0).num_labels(), 4u);
  EXPECT_EQ(resp.models(1).name(), "beliefonly");
  EXPECT_FALSE(resp.models(1).accepts_images());
}

// Every test track, both arms: the episode starts mid-range, the client moves
// to the frame nearest each requested target and sends its PNG. The server's
// posterior must equal, step by step, that of a twin episode fed the beliefs
// the runtime computes in-process (so the image path is the belief path), and
// after 3 observations the label must be right on most tracks.
TEST_F(AorImageTest, ImageEpisodesReachTheRightLabel) {
  constexpr int kSteps = 4;
  int episodes = 0, correct_first = 0, correct_final = 0;
  double ms_total = 0;
  int ms_count = 0;
  for (const learn::ImageTrack& t : dataset_->tracks) {
    if (t.split != learn::Split::kTest) continue;
    const v1::Arm arm = t.arm == aor::Arm::kLeft ? v1::ARM_LEFT : v1::ARM_RIGHT;
    for (size_t start = 0; start < t.frames.size(); start += 4) {
      size_t frame = start;
      const std::string image_ep = Start("coil4", arm, t.frames[frame].angle, kSteps);
      const std::string belief_ep = Start("coil4", arm, t.frames[frame].angle, kSteps);
      ++episodes;
      for (int step = 1; step <= kSteps; ++step) {
        v1::ObserveRequest req = ImageRequest(image_ep, t, frame);
        v1::ObserveResponse got;
        grpc::Status s = Observe(req, &got);
        ASSERT_TRUE(s.ok()) << t.id << " step " << step << ": " << s.error_message();

        const learn::ImageFrame& f = t.frames[frame];
        cv::Mat bgr = cv::imread(dataset_->ImagePath(f).string(), cv::IMREAD_COLOR);
        auto t0 = std::chrono::steady_clock::now();
        auto b = runtime_->BeliefFromImage(bgr, f.bbox);
        ms_total += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0)
                        .count();
        ++ms_count;
        ASSERT_TRUE(b.ok()) << b.status();
        v1::ObserveRequest breq;
        breq.set_episode_id(belief_ep);
        breq.set_wrist_angle(f.angle);
        breq.set_include_posterior(true);
        for (float p : *b) breq.mutable_belief()->add_probabilities(p);
        v1::ObserveResponse want;
        ASSERT_TRUE(Observe(breq, &want).ok());

        ASSERT_EQ(got.posterior_size(), 4);
        for (int c = 0; c < 4; ++c) EXPECT_FLOAT_EQ(got.posterior(c), want.posterior(c)) << c;
        EXPECT_EQ(got.predicted_label_index(), want.predicted_label_index());
        EXPECT_EQ(got.next_action().target_angle(), want.next_action().target_angle());
        EXPECT_EQ(got.step(), static_cast<uint32_t>(step));
        const bool right = got.predicted_label_index() == static_cast<uint32_t>(t.label);
        if (step == 1) correct_first += right;
        if (got.done()) {
          EXPECT_EQ(step, kSteps);
          EXPECT_EQ(got.done_reason(), v1::DONE_REASON_BUDGET);
          correct_final += right;
          break;
        }
        ASSERT_TRUE(got.has_next_action());
        frame = t.NearestFrame(got.next_action().target_angle());
      }
    }
  }
  std::printf(
      "image episodes: %d, correct after 1 view %d, after %d views %d; "
      "BeliefFromImage %.3f ms per 96x96 image\n",
      episodes, correct_first, kSteps, correct_final, ms_total / ms_count);
  EXPECT_EQ(episodes, 72);  // 4 objects x 2 arms x 1 test grasp x 9 starts
  // Deterministic (seeded data, training and episodes). This classifier's
  // test accuracy is 0.569 per view; fusing 4 novel views must beat one.
  EXPECT_GE(correct_final, correct_first + 8);
  EXPECT_GE(correct_final, 45);  // measured 48 of 72 (37 after one view)
}

TEST_F(AorImageTest, ImageOnBeliefOnlyModelIsFailedPrecondition) {
  const std::string id = Start("beliefonly", v1::ARM_LEFT, 0.5, 3, "random");
  v1::ObserveRequest req = AnyImageRequest(id);
  req.set_wrist_angle(0.5);
  v1::ObserveResponse resp;
  grpc::Status s = Observe(req, &resp);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_EQ(s.error_message(),
            "model beliefonly has no image classifier; send belief observations");
}

TEST_F(AorImageTest, UndecodableImageIsInvalidArgument) {
  const std::string id = Start("coil4", v1::ARM_LEFT, 0.5, 3);
  v1::ObserveRequest req = AnyImageRequest(id);
  std::string png = req.image().image().encoded();
  req.mutable_image()->mutable_image()->set_encoded(png.substr(0, png.size() / 2));  // truncated
  v1::ObserveResponse resp;
  grpc::Status s = Observe(req, &resp);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("image.image"));

  req.mutable_image()->mutable_image()->set_encoded("not an image at all");
  s = Observe(req, &resp);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("image.image"));

  req.mutable_image()->clear_image();
  s = Observe(req, &resp);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);

  // A failed observation does not count: the episode still takes step 1.
  v1::ObserveRequest ok = AnyImageRequest(id);
  ok.set_step(1);
  EXPECT_TRUE(Observe(ok, &resp).ok());
}

TEST_F(AorImageTest, ImageAboveThePixelLimitIsResourceExhausted) {
  const std::string id = Start("coil4", v1::ARM_LEFT, 0.5, 3);
  v1::ObserveRequest req = AnyImageRequest(id);
  std::vector<uchar> png;
  ASSERT_TRUE(cv::imencode(".png", cv::Mat(1001, 1000, CV_8UC3, cv::Scalar::all(0)), png));
  req.mutable_image()->mutable_image()->set_encoded(std::string(png.begin(), png.end()));
  req.mutable_image()->clear_bbox();
  v1::ObserveResponse resp;
  grpc::Status s = Observe(req, &resp);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << s.error_message();
}

TEST_F(AorImageTest, BadBoxesAreInvalidArgument) {
  const std::string id = Start("coil4", v1::ARM_LEFT, 0.5, 3);
  v1::ObserveRequest req = AnyImageRequest(id);
  v1::ObserveResponse resp;
  struct Case {
    float x, y, w, h;
    const char* message;
  };
  const Case cases[] = {
      {90, 10, 20, 20,
       "image.bbox (x=90, y=10, width=20, height=20) is not inside the 96x96 image"},
      {-1, 0, 10, 10, "image.bbox (x=-1, y=0, width=10, height=10) is not inside the 96x96 image"},
      {10, 10, 0, 0, "image.bbox is 0x0 pixels; width and height must be >= 4"},
      {10, 10, 30, 3, "image.bbox is 30x3 pixels; width and height must be >= 4"},
      {NAN, 10, 30, 30, "image.bbox (x=nan, y=10, width=30, height=30) must be finite"},
  };
  for (const Case& c : cases) {
    v1::Box* b = req.mutable_image()->mutable_bbox();
    b->set_x(c.x);
    b->set_y(c.y);
    b->set_width(c.w);
    b->set_height(c.h);
    grpc::Status s = Observe(req, &resp);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << c.message;
    EXPECT_EQ(s.error_message(), c.message);
  }
  // The whole image as the box is fine, and so is no box at all.
  req.mutable_image()->mutable_bbox()->set_x(0);
  req.mutable_image()->mutable_bbox()->set_y(0);
  req.mutable_image()->mutable_bbox()->set_width(96);
  req.mutable_image()->mutable_bbox()->set_height(96);
  EXPECT_TRUE(Observe(req, &resp).ok());
}

TEST_F(AorImageTest, NoObservationNamesBothKinds) {
  const std::string id = Start("coil4", v1::ARM_LEFT, 0.5, 3);
  v1::ObserveRequest req;
  req.set_episode_id(id);
  req.set_wrist_angle(0.5);
  v1::ObserveResponse resp;
  grpc::Status s = Observe(req, &resp);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("set belief.probabilities (4 entries"));
  EXPECT_THAT(s.error_message(), HasSubstr("or image (an ImageObservation"));
}

}  // namespace
}  // namespace rubi::testing
