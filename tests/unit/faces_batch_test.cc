// Batched per-face nets (faceapi_nets.h RunBgrBatch, net_backend.h RunBatch): a batch gives each
// crop the result RunBgr gives it alone, in order, also past kMaxBatch (chunks) and with crops
// of different sizes; on both backends. FacePipeline::Analyze answers the same with
// PipelineConfig::batch_faces on and off. Needs the face-api weights (scripts/fetch-face-models.sh)
// and Yale under ${RUBI_SHARED_DIR}/data/faces; skips with the reason otherwise.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "models/faces/faceapi_nets.h"
#include "models/faces/pipeline.h"

namespace rubi::faces {
namespace {

namespace fs = std::filesystem;

const fs::path kRepo = fs::path(__FILE__).parent_path().parent_path().parent_path();

fs::path ModelDir() {
  const char* m = std::getenv("RUBI_MODELS");
  return (m && *m ? fs::path(m) : kRepo / "var" / "models") / "face-api";
}

// kMaxBatch + 2 crops of different sizes and positions from Yale photos.
std::vector<cv::Mat> Crops() {
  const char* s = std::getenv("RUBI_SHARED_DIR");
  const fs::path yale = fs::path(s && *s ? s : RUBI_SHARED_DIR) / "data/faces/yale/png";
  std::vector<cv::Mat> crops;
  const char* names[] = {"subject01.normal",    "subject02.happy", "subject03.sad",
                         "subject04.surprised", "subject05.wink",  "subject06.sleepy"};
  for (int i = 0; i < internal::kMaxBatch + 2; ++i) {
    cv::Mat img = cv::imread((yale / (std::string(names[i % 6]) + ".png")).string());
    if (img.empty()) return {};
    crops.push_back(img(cv::Rect(80 + 3 * i, 40 + 2 * i, 140 + 7 * i, 160 - 5 * i)).clone());
  }
  return crops;
}

template <typename A, typename B>
double MaxDiff(const A& a, const B& b) {
  double m = 0;
  for (size_t i = 0; i < a.size(); ++i) m = std::max(m, std::abs(double(a[i]) - double(b[i])));
  return m;
}

class FacesBatch : public ::testing::TestWithParam<NetBackend> {
 protected:
  void SetUp() override {
    if (!fs::exists(ModelDir() / "face_recognition_model-weights_manifest.json")) {
      GTEST_SKIP() << "face-api weights not found in " << ModelDir()
                   << " - run scripts/fetch-face-models.sh";
    }
    crops_ = Crops();
    if (crops_.empty()) GTEST_SKIP() << "Yale not found under RUBI_SHARED_DIR/data/faces";
  }
  std::vector<cv::Mat> crops_;
};

TEST_P(FacesBatch, LandmarksMatchOneByOne) {
  auto net = FaceLandmark68Net::Create(ModelDir(), false, GetParam());
  ASSERT_TRUE(net.ok()) << net.status();
  auto batch = (*net)->RunBgrBatch(crops_);
  ASSERT_TRUE(batch.ok()) << batch.status();
  ASSERT_EQ(batch->size(), crops_.size());
  for (size_t i = 0; i < crops_.size(); ++i) {
    auto one = (*net)->RunBgr(crops_[i]);
    ASSERT_TRUE(one.ok());
    for (int k = 0; k < 68; ++k) {
      EXPECT_NEAR((*batch)[i][k].x, (*one)[k].x, 1e-4) << "crop " << i << " point " << k;
      EXPECT_NEAR((*batch)[i][k].y, (*one)[k].y, 1e-4) << "crop " << i << " point " << k;
    }
  }
}

TEST_P(FacesBatch, DescriptorsMatchOneByOne) {
  auto net = FaceRecognitionNet::Create(ModelDir(), GetParam());
  ASSERT_TRUE(net.ok()) << net.status();
  auto batch = (*net)->RunBgrBatch(crops_);
  ASSERT_TRUE(batch.ok()) << batch.status();
  ASSERT_EQ(batch->size(), crops_.size());
  for (size_t i = 0; i < crops_.size(); ++i) {
    auto one = (*net)->RunBgr(crops_[i]);
    ASSERT_TRUE(one.ok());
    EXPECT_LE(MaxDiff((*batch)[i], *one), 1e-5) << "crop " << i;
  }
  // Different crops give different descriptors (the batch is not one image repeated).
  EXPECT_GT(MaxDiff((*batch)[0], (*batch)[1]), 1e-2);
}

TEST_P(FacesBatch, ExpressionsMatchOneByOne) {
  auto net = FaceExpressionNet::Create(ModelDir(), GetParam());
  ASSERT_TRUE(net.ok()) << net.status();
  auto batch = (*net)->RunBgrBatch(crops_);
  ASSERT_TRUE(batch.ok()) << batch.status();
  ASSERT_EQ(batch->size(), crops_.size());
  for (size_t i = 0; i < crops_.size(); ++i) {
    auto one = (*net)->RunBgr(crops_[i]);
    ASSERT_TRUE(one.ok());
    EXPECT_LE(MaxDiff((*batch)[i], *one), 1e-6) << "crop " << i;
  }
  auto empty = (*net)->RunBgrBatch({});
  ASSERT_TRUE(empty.ok());
  EXPECT_TRUE(empty->empty());
}

// Three Yale scenes side by side on a 960x243 frame, as the benchmark frames are laid out.
TEST_P(FacesBatch, AnalyzeIsTheSameWithAndWithoutBatching) {
  const char* s = std::getenv("RUBI_SHARED_DIR");
  const fs::path yale = fs::path(s && *s ? s : RUBI_SHARED_DIR) / "data/faces/yale/png";
  cv::Mat frame(243, 960, CV_8UC3, cv::Scalar::all(120));
  const char* names[] = {"subject02.normal", "subject05.happy", "subject09.surprised"};
  for (int i = 0; i < 3; ++i) {
    cv::Mat img = cv::imread((yale / (std::string(names[i]) + ".png")).string());
    ASSERT_FALSE(img.empty()) << names[i];
    img.copyTo(frame(cv::Rect(320 * i, 0, img.cols, img.rows)));
  }
  std::vector<FrameResult> results;
  for (bool batch : {false, true}) {
    PipelineConfig c;
    c.detector.kind = DetectorKind::kTinyFaceDetector;
    c.detector.faceapi_dir = ModelDir();
    c.detector.net_backend = GetParam();
    c.workers = 1;
    c.batch_faces = batch;
    auto p = FacePipeline::Create(c);
    ASSERT_TRUE(p.ok()) << p.status();
    auto r = (*p)->Analyze(frame, nullptr);
    ASSERT_TRUE(r.ok()) << r.status();
    results.push_back(*std::move(r));
  }
  const std::vector<AnalyzedFace>& one = results[0].faces;
  const std::vector<AnalyzedFace>& batched = results[1].faces;
  ASSERT_EQ(one.size(), 3u);
  ASSERT_EQ(batched.size(), one.size());
  for (size_t i = 0; i < one.size(); ++i) {
    ASSERT_EQ(one[i].landmarks.size(), batched[i].landmarks.size());
    for (size_t k = 0; k < one[i].landmarks.size(); ++k) {
      EXPECT_NEAR(one[i].landmarks[k].x, batched[i].landmarks[k].x, 1e-3) << i << " " << k;
      EXPECT_NEAR(one[i].landmarks[k].y, batched[i].landmarks[k].y, 1e-3) << i << " " << k;
    }
    ASSERT_EQ(one[i].feature.size(), 128u) << "face " << i;
    ASSERT_EQ(batched[i].feature.size(), one[i].feature.size()) << "face " << i;
    EXPECT_LE(MaxDiff(one[i].feature, batched[i].feature), 1e-4) << "face " << i;
    const Expressions& a = one[i].expressions;
    const Expressions& b = batched[i].expressions;
    EXPECT_LE(MaxDiff(std::vector<float>{a.anger, a.disgust, a.fear, a.joy, a.sadness, a.surprise,
                                         a.neutral},
                      std::vector<float>{b.anger, b.disgust, b.fear, b.joy, b.sadness, b.surprise,
                                         b.neutral}),
              1e-5)
        << "face " << i;
  }
}

INSTANTIATE_TEST_SUITE_P(Backends, FacesBatch,
                         ::testing::Values(NetBackend::kXnnpack, NetBackend::kOpenCv),
                         [](const ::testing::TestParamInfo<NetBackend>& info) {
                           return std::string(NetBackendName(info.param));
                         });

}  // namespace
}  // namespace rubi::faces
