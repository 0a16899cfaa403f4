// TensorFlow.js weight loading and the package-exact preprocessing of models/faces, on small
// hand-made manifests and images whose expected values are computed by hand.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "models/faces/faceapi_nets.h"
#include "models/faces/preprocess.h"
#include "models/faces/tfjs_weights.h"

namespace rubi::faces {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

class TfjsWeightsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("faceapi_weights_test_" +
            std::to_string(::testing::UnitTest::GetInstance()->random_seed()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  void Write(const std::string& name, const std::string& bytes) {
    std::ofstream(dir_ / name, std::ios::binary) << bytes;
  }
  template <typename T>
  static std::string Bytes(T v) {
    return std::string(reinterpret_cast<const char*>(&v), sizeof(T));
  }
  // float32 a=[1.5, -2]; uint8 q (scale 0.5, min -1) = [0, 2, 255]; float32 b=[3.25] (at the
  // unaligned offset 11); float16 h=[1.0, -2.0]. 19 bytes over two shards.
  std::string Payload() {
    return Bytes(1.5f) + Bytes(-2.0f) + std::string("\x00\x02\xff", 3) + Bytes(3.25f) +
           Bytes(uint16_t{0x3C00}) + Bytes(uint16_t{0xC000});
  }
  void WriteManifest(const std::string& paths) {
    Write("m.json", "[{\"paths\": " + paths + R"(, "weights": [
      {"name": "a", "shape": [2], "dtype": "float32"},
      {"name": "q", "shape": [3], "dtype": "float32",
       "quantization": {"dtype": "uint8", "scale": 0.5, "min": -1.0}},
      {"name": "b", "shape": [1, 1], "dtype": "float32"},
      {"name": "h", "shape": [2], "dtype": "float32", "quantization": {"dtype": "float16"}}]}])");
  }

  fs::path dir_;
};

TEST_F(TfjsWeightsTest, DecodesAllEncodingsAcrossShards) {
  const std::string p = Payload();
  Write("s1.bin", p.substr(0, 10));
  Write("s2.bin", p.substr(10));
  WriteManifest(R"(["s1.bin", "s2.bin"])");
  auto w = TfjsWeights::Load(dir_ / "m.json");
  ASSERT_TRUE(w.ok()) << w.status();
  EXPECT_EQ(w->tensors().size(), 4u);
  EXPECT_THAT((*w->Get("a"))->values, ::testing::ElementsAre(1.5f, -2.0f));
  EXPECT_THAT((*w->Get("q"))->values, ::testing::ElementsAre(-1.0f, 0.0f, 126.5f));
  EXPECT_THAT((*w->Get("b", {1, 1}))->values, ::testing::ElementsAre(3.25f));
  EXPECT_THAT((*w->Get("h", {-1}))->values, ::testing::ElementsAre(1.0f, -2.0f));
}

TEST_F(TfjsWeightsTest, ShardLongerThanTensorsIsDataLoss) {
  Write("s.bin", Payload() + "x");
  WriteManifest(R"(["s.bin"])");
  auto w = TfjsWeights::Load(dir_ / "m.json");
  ASSERT_EQ(w.status().code(), absl::StatusCode::kDataLoss);
  EXPECT_THAT(w.status().message(), HasSubstr("tensors use 19 bytes"));
  EXPECT_THAT(w.status().message(), HasSubstr("hold 20"));
}

TEST_F(TfjsWeightsTest, TruncatedShardNamesTheTensor) {
  Write("s.bin", Payload().substr(0, 12));
  WriteManifest(R"(["s.bin"])");
  auto w = TfjsWeights::Load(dir_ / "m.json");
  ASSERT_EQ(w.status().code(), absl::StatusCode::kDataLoss);
  EXPECT_THAT(w.status().message(), HasSubstr("tensor 'b'"));
  EXPECT_THAT(w.status().message(), HasSubstr("m.json"));
}

TEST_F(TfjsWeightsTest, MissingShardIsNotFound) {
  WriteManifest(R"(["nope.bin"])");
  auto w = TfjsWeights::Load(dir_ / "m.json");
  ASSERT_EQ(w.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(w.status().message(), HasSubstr("nope.bin"));
}

TEST_F(TfjsWeightsTest, GetChecksNameAndShape) {
  Write("s.bin", Payload());
  WriteManifest(R"(["s.bin"])");
  auto w = TfjsWeights::Load(dir_ / "m.json");
  ASSERT_TRUE(w.ok()) << w.status();
  auto missing = w->Get("conv0/filters");
  EXPECT_EQ(missing.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(missing.status().message(), HasSubstr("'conv0/filters'"));
  auto shape = w->Get("a", {3});
  EXPECT_EQ(shape.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(shape.status().message(), HasSubstr("has shape [2], expected [3]"));
}

TEST_F(TfjsWeightsTest, MalformedManifestsAreInvalidArgument) {
  Write("obj.json", R"({"paths": [], "weights": []})");
  EXPECT_EQ(TfjsWeights::Load(dir_ / "obj.json").status().code(),
            absl::StatusCode::kInvalidArgument);
  Write("bad.json", "[{");
  EXPECT_EQ(TfjsWeights::Load(dir_ / "bad.json").status().code(),
            absl::StatusCode::kInvalidArgument);
  Write("s.bin", std::string(4, '\0'));
  Write(
      "dtype.json",
      R"([{"paths": ["s.bin"], "weights": [{"name": "z", "shape": [1], "dtype": "complex64"}]}])");
  auto s = TfjsWeights::Load(dir_ / "dtype.json").status();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("complex64"));
  EXPECT_EQ(TfjsWeights::Load(dir_ / "absent.json").status().code(), absl::StatusCode::kNotFound);
}

TEST_F(TfjsWeightsTest, NetCreateReportsMissingModelFile) {
  auto net = FaceExpressionNet::Create(dir_);
  ASSERT_EQ(net.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(net.status().message(), HasSubstr("face_expression_model-weights_manifest.json"));
}

TEST(TinyFaceDetectorOptions, RejectsInputSizeNotMultipleOf32) {
  auto d = TinyFaceDetector::Create("/nonexistent", {400, 0.5f, 0.4f});
  ASSERT_EQ(d.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(d.status().message(), HasSubstr("400"));
}

cv::Mat Grey(int rows, int cols, std::vector<float> v) {
  cv::Mat m(rows, cols, CV_32FC3);
  for (int i = 0; i < rows * cols; ++i) m.at<cv::Vec3f>(i / cols, i % cols) = cv::Vec3f::all(v[i]);
  return m;
}

TEST(Preprocess, PadToSquareCentredPutsTheLargerHalfAfter) {
  const cv::Mat img = Grey(2, 5, {1, 1, 1, 1, 1, 2, 2, 2, 2, 2});
  const cv::Mat c = PadToSquare(img, true);  // diff 3: 1 row before, round(1.5) = 2 after
  ASSERT_EQ(c.rows, 5);
  EXPECT_EQ(c.at<cv::Vec3f>(0, 0)[0], 0.0f);
  EXPECT_EQ(c.at<cv::Vec3f>(1, 0)[0], 1.0f);
  EXPECT_EQ(c.at<cv::Vec3f>(2, 4)[0], 2.0f);
  EXPECT_EQ(c.at<cv::Vec3f>(3, 0)[0], 0.0f);
  const cv::Mat b = PadToSquare(img, false);  // detectors: everything at the bottom
  EXPECT_EQ(b.at<cv::Vec3f>(0, 0)[0], 1.0f);
  EXPECT_EQ(b.at<cv::Vec3f>(2, 0)[0], 0.0f);
}

TEST(Preprocess, ResizeBilinearHasNoHalfPixelOffset) {
  // 2x2 -> 4x4: source coordinate = destination * 0.5, clamped at the last pixel.
  const cv::Mat r = ResizeBilinearTf(Grey(2, 2, {0, 10, 20, 30}), 4);
  EXPECT_FLOAT_EQ(r.at<cv::Vec3f>(0, 0)[0], 0.0f);
  EXPECT_FLOAT_EQ(r.at<cv::Vec3f>(0, 1)[0], 5.0f);
  EXPECT_FLOAT_EQ(r.at<cv::Vec3f>(0, 3)[0], 10.0f);
  EXPECT_FLOAT_EQ(r.at<cv::Vec3f>(1, 1)[2], 15.0f);
  EXPECT_FLOAT_EQ(r.at<cv::Vec3f>(2, 0)[1], 20.0f);
  EXPECT_FLOAT_EQ(r.at<cv::Vec3f>(3, 3)[0], 30.0f);
}

// PrepareSquareInput reads the 8-bit image in place; it must equal the three-step definition
// bit for bit for every layout it accepts.
TEST(Preprocess, PrepareSquareInputEqualsPadThenResize) {
  cv::RNG rng(7);
  int checked = 0;
  for (int type : {CV_8UC3, CV_8UC1, CV_8UC4}) {
    for (cv::Size sz : {cv::Size(64, 48), cv::Size(37, 71), cv::Size(90, 90), cv::Size(23, 20)}) {
      cv::Mat img(sz, type);
      rng.fill(img, cv::RNG::UNIFORM, 0, 256);
      for (bool center : {false, true}) {
        for (int size : {32, 50, 112}) {
          auto rgb = ToRgbFloat(img);
          ASSERT_TRUE(rgb.ok());
          const cv::Mat square = PadToSquare(*rgb, center);
          const cv::Mat want = square.rows == size ? square : ResizeBilinearTf(square, size);
          auto got = PrepareSquareInput(img, size, center);
          ASSERT_TRUE(got.ok()) << got.status();
          ASSERT_EQ(got->type(), CV_32FC3);
          ASSERT_EQ(got->size(), want.size());
          EXPECT_EQ(cv::norm(*got, want, cv::NORM_INF), 0.0)
              << "type " << type << " " << sz << " center " << center << " size " << size;
          ++checked;
        }
      }
    }
  }
  EXPECT_EQ(checked, 3 * 4 * 2 * 3);
  EXPECT_EQ(PrepareSquareInput(cv::Mat(4, 4, CV_16UC1), 8, true).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(PrepareSquareInput(cv::Mat(), 8, true).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(Preprocess, BgrBecomesRgbAndBlobIsNchwNormalised) {
  cv::Mat bgr(1, 2, CV_8UC3);
  bgr.at<cv::Vec3b>(0, 0) = {10, 20, 30};  // B, G, R
  bgr.at<cv::Vec3b>(0, 1) = {40, 50, 60};
  auto rgb = ToRgbFloat(bgr);
  ASSERT_TRUE(rgb.ok());
  EXPECT_EQ(rgb->at<cv::Vec3f>(0, 0)[0], 30.0f);
  const cv::Mat blob = ToNchwBlob(*rgb, {10.0f, 0.0f, 0.0f}, 2.0f);
  ASSERT_EQ(blob.size[1], 3);
  const float* v = blob.ptr<float>();  // planes R, G, B of 2 pixels each
  EXPECT_THAT(std::vector<float>(v, v + 6), ::testing::ElementsAre(10, 25, 10, 25, 5, 20));
  EXPECT_EQ(ToRgbFloat(cv::Mat()).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(ToRgbFloat(cv::Mat(2, 2, CV_16UC3)).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace rubi::faces
