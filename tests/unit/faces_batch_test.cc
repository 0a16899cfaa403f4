// Batched per-face nets (faceapi_nets.h RunBgrBatch, net_backend.h RunBatch): a batch gives each
// crop the result RunBgr gives it alone, in order, also past kMaxBatch (chunks) and with crops
// of different sizes; on both backends. Needs the face-api weights (scripts/fetch-face-models.sh)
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

INSTANTIATE_TEST_SUITE_P(Backends, FacesBatch,
                         ::testing::Values(NetBackend::kXnnpack, NetBackend::kOpenCv),
                         [](const ::testing::TestParamInfo<NetBackend>& info) {
                           return std::string(NetBackendName(info.param));
                         });

}  // namespace
}  // namespace rubi::faces
