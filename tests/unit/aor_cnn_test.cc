// The serving side of DAOR's observation network (models/aor/cnn.h and the
// "features": "cnn" image classifier of models/aor_learn/observation.h):
// convolution, pooling and dense layers against a direct loop reference, the
// file round trip through ObservationModelRuntime, and every malformed file
// refused with the file and key named.
#include <cmath>
#include <fstream>
#include <random>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "models/aor/cnn.h"
#include "models/aor_learn/observation.h"
#include "nlohmann/json.hpp"
#include "opencv2/imgproc.hpp"

namespace rubi::aor {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

CnnLayer Conv(int in, int out, int k, int stride, int pad, bool relu, std::mt19937& rng) {
  std::normal_distribution<float> n(0.0f, 0.3f);
  CnnLayer l;
  l.type = CnnLayer::Type::kConv;
  l.kernel = k;
  l.stride = stride;
  l.padding = pad;
  l.relu = relu;
  l.weight.resize(out, in * k * k);
  for (int i = 0; i < l.weight.size(); ++i) l.weight.data()[i] = n(rng);
  l.bias.resize(out);
  for (int i = 0; i < out; ++i) l.bias[i] = n(rng);
  return l;
}

CnnLayer Pool(int s) {
  CnnLayer l;
  l.type = CnnLayer::Type::kMaxPool;
  l.pool = s;
  return l;
}

CnnLayer Dense(int in, int out, bool relu, std::mt19937& rng) {
  std::normal_distribution<float> n(0.0f, 0.3f);
  CnnLayer l;
  l.type = CnnLayer::Type::kDense;
  l.relu = relu;
  l.weight.resize(out, in);
  for (int i = 0; i < l.weight.size(); ++i) l.weight.data()[i] = n(rng);
  l.bias.resize(out);
  for (int i = 0; i < out; ++i) l.bias[i] = n(rng);
  return l;
}

// 1x20x20 -> conv 5/2 pad 2 (4x10x10) -> pool 2 (4x5x5) -> conv 3 pad 1
// (3x5x5) -> dense 75 -> 6 relu -> dense 4.
ConvNet SmallNet(std::mt19937& rng) {
  ConvNet net;
  net.input = {1, 20, 20};
  net.layers = {Conv(1, 4, 5, 2, 2, true, rng), Pool(2), Conv(4, 3, 3, 1, 1, false, rng),
                Dense(75, 6, true, rng), Dense(6, 4, false, rng)};
  return net;
}

// Direct definition of each layer, one output value at a time.
std::vector<float> Reference(const ConvNet& net, std::vector<float> x) {
  CnnShape s = net.input;
  for (const CnnLayer& l : net.layers) {
    std::vector<float> y;
    if (l.type == CnnLayer::Type::kConv) {
      const int oc = static_cast<int>(l.weight.rows()), k = l.kernel;
      const int oh = (s.height + 2 * l.padding - k) / l.stride + 1;
      const int ow = (s.width + 2 * l.padding - k) / l.stride + 1;
      y.assign(static_cast<size_t>(oc) * oh * ow, 0.0f);
      for (int o = 0; o < oc; ++o)
        for (int i = 0; i < oh; ++i)
          for (int j = 0; j < ow; ++j) {
            double acc = l.bias[o];
            for (int c = 0; c < s.channels; ++c)
              for (int u = 0; u < k; ++u)
                for (int v = 0; v < k; ++v) {
                  const int yy = i * l.stride - l.padding + u, xx = j * l.stride - l.padding + v;
                  if (yy < 0 || xx < 0 || yy >= s.height || xx >= s.width) continue;
                  acc += l.weight(o, (c * k + u) * k + v) *
                         x[(static_cast<size_t>(c) * s.height + yy) * s.width + xx];
                }
            y[(static_cast<size_t>(o) * oh + i) * ow + j] =
                static_cast<float>(l.relu ? std::max(acc, 0.0) : acc);
          }
      s = {oc, oh, ow};
    } else if (l.type == CnnLayer::Type::kMaxPool) {
      const int oh = s.height / l.pool, ow = s.width / l.pool;
      y.assign(static_cast<size_t>(s.channels) * oh * ow, -1e30f);
      for (int c = 0; c < s.channels; ++c)
        for (int i = 0; i < oh * l.pool; ++i)
          for (int j = 0; j < ow * l.pool; ++j) {
            float& m = y[(static_cast<size_t>(c) * oh + i / l.pool) * ow + j / l.pool];
            m = std::max(m, x[(static_cast<size_t>(c) * s.height + i) * s.width + j]);
          }
      s = {s.channels, oh, ow};
    } else {
      y.assign(l.weight.rows(), 0.0f);
      for (int o = 0; o < l.weight.rows(); ++o) {
        double acc = l.bias[o];
        for (int i = 0; i < l.weight.cols(); ++i) acc += l.weight(o, i) * x[i];
        y[o] = static_cast<float>(l.relu ? std::max(acc, 0.0) : acc);
      }
      s = {static_cast<int>(y.size()), 1, 1};
    }
    x = std::move(y);
  }
  return x;
}

TEST(ConvNet, ForwardMatchesTheDirectDefinition) {
  std::mt19937 rng(3);
  const ConvNet net = SmallNet(rng);
  ASSERT_TRUE(net.Validate("test", 4).ok()) << net.Validate("test", 4);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  for (int trial = 0; trial < 5; ++trial) {
    std::vector<float> x(400);
    for (float& v : x) v = u(rng);
    auto y = net.Forward(x);
    ASSERT_TRUE(y.ok()) << y.status();
    const std::vector<float> want = Reference(net, x);
    ASSERT_EQ(y->size(), 4);
    for (int i = 0; i < 4; ++i) EXPECT_NEAR((*y)[i], want[i], 1e-4) << "output " << i;
  }
  EXPECT_EQ(net.Forward(std::vector<float>(399)).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(ConvNet, ValidateNamesTheLayerThatDoesNotMatchItsInput) {
  std::mt19937 rng(4);
  ConvNet net = SmallNet(rng);
  net.input.channels = 3;  // the first conv reads 1 channel
  absl::Status s = net.Validate("m/observation_classifier.json", 4);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(),
              HasSubstr("m/observation_classifier.json: key 'network.layers[0].weight'"));
  EXPECT_THAT(s.message(), HasSubstr("does not match its declared input"));
  net = SmallNet(rng);
  net.input.height = 24;  // 3x6x6 = 108 reach the dense layer, it takes 75
  net.input.width = 24;
  s = net.Validate("f.json", 4);
  EXPECT_THAT(s.message(), HasSubstr("'network.layers[3].weight' has 75 inputs"));
  EXPECT_THAT(s.message(), HasSubstr("108"));
  net = SmallNet(rng);
  s = net.Validate("f.json", 5);
  EXPECT_THAT(s.message(), HasSubstr("gives 4 outputs but the classifier has 5 labels"));
}

class CnnClassifierFile : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("aor_cnn_" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    std::mt19937 rng(5);
    net_ = SmallNet(rng);
    ASSERT_TRUE(learn::SaveCnnClassifier(labels_, net_, 1.0, dir_).ok());
  }
  void TearDown() override { fs::remove_all(dir_); }

  nlohmann::json ReadJson() {
    std::ifstream in(dir_ / "observation_classifier.json");
    return nlohmann::json::parse(in);
  }
  void WriteJson(const nlohmann::json& j) {
    std::ofstream(dir_ / "observation_classifier.json") << j.dump(2);
  }
  absl::Status Load() { return learn::ObservationModelRuntime::Create(dir_).status(); }

  fs::path dir_;
  ConvNet net_;
  std::vector<std::string> labels_ = {"a", "b", "c", "d"};
};

TEST_F(CnnClassifierFile, RoundTripGivesTheNetworksSoftmax) {
  auto rt = learn::ObservationModelRuntime::Create(dir_);
  ASSERT_TRUE(rt.ok()) << rt.status();
  ASSERT_NE((*rt)->cnn(), nullptr);
  EXPECT_EQ((*rt)->classifier().labels, labels_);
  cv::Mat img(40, 50, CV_8UC3);
  cv::randu(img, 0, 255);
  const cv::Rect box(5, 8, 30, 24);
  auto b = (*rt)->BeliefFromImage(img, box);
  ASSERT_TRUE(b.ok()) << b.status();
  auto x = learn::CnnCrop(img, box, net_.input);
  ASSERT_TRUE(x.ok());
  const std::vector<float> logits = Reference(net_, *x);
  double z = 0;
  for (float l : logits) z += std::exp(l);
  double sum = 0;
  for (int i = 0; i < 4; ++i) {
    EXPECT_NEAR((*b)[i], std::exp(logits[i]) / z, 1e-5);
    sum += (*b)[i];
  }
  EXPECT_NEAR(sum, 1.0, 1e-5);
  // The crop: grey, resized, scaled to [0, 1].
  cv::Mat grey, small;
  cv::cvtColor(img(box), grey, cv::COLOR_BGR2GRAY);
  cv::resize(grey, small, cv::Size(20, 20), 0, 0, cv::INTER_AREA);
  EXPECT_FLOAT_EQ((*x)[21], small.at<uint8_t>(1, 1) / 255.0f);
  EXPECT_EQ((*rt)->BeliefFromImage(img, cv::Rect(100, 100, 10, 10)).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST_F(CnnClassifierFile, MissingArrayFileIsNotFoundNamingKeyAndFile) {
  fs::remove(dir_ / "obs_cnn_l2_weight.npy");
  absl::Status s = Load();
  EXPECT_EQ(s.code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(s.message(),
              HasSubstr("observation_classifier.json: key 'network.layers[2].weight'"));
  EXPECT_THAT(s.message(), HasSubstr("obs_cnn_l2_weight.npy"));
}

TEST_F(CnnClassifierFile, NetworkThatDoesNotMatchItsDeclaredInputIsRefused) {
  nlohmann::json j = ReadJson();
  j["network"]["input"]["width"] = 28;
  WriteJson(j);
  absl::Status s = Load();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("key 'network.layers[3].weight'"));
  EXPECT_THAT(s.message(), HasSubstr("does not match its declared input"));

  j = ReadJson();
  j["network"]["input"]["width"] = 20;
  j["network"]["input"]["channels"] = 3;
  WriteJson(j);
  s = Load();
  EXPECT_THAT(s.message(), HasSubstr("key 'network.layers[0].weight' has 1 input channels"));
}

TEST_F(CnnClassifierFile, MalformedFieldsAreNamed) {
  struct Case {
    const char* what;
    std::function<void(nlohmann::json&)> edit;
    const char* key;
  };
  const std::vector<Case> cases = {
      {"no input", [](nlohmann::json& j) { j["network"].erase("input"); }, "'network.input'"},
      {"huge input", [](nlohmann::json& j) { j["network"]["input"]["height"] = 100000; },
       "'network.input.height'"},
      {"unknown layer", [](nlohmann::json& j) { j["network"]["layers"][1]["type"] = "lstm"; },
       "'network.layers[1].type'"},
      {"bad activation",
       [](nlohmann::json& j) { j["network"]["layers"][0]["activation"] = "tanh"; },
       "'network.layers[0].activation'"},
      {"path in a file name",
       [](nlohmann::json& j) { j["network"]["layers"][0]["weight"] = "../x.npy"; },
       "'network.layers[0].weight' must be a plain file name"},
      {"stride 0", [](nlohmann::json& j) { j["network"]["layers"][0]["stride"] = 0; },
       "'network.layers[0].stride'"},
      {"fewer labels",
       [](nlohmann::json& j) {
         j["labels"] = {"a", "b", "c"};
       },
       "gives 4 outputs but the classifier has 3 labels"},
      {"no network", [](nlohmann::json& j) { j.erase("network"); }, "'network' is missing"},
      {"bad temperature", [](nlohmann::json& j) { j["temperature"] = -1; }, "'temperature'"},
  };
  const nlohmann::json good = ReadJson();
  for (const Case& c : cases) {
    nlohmann::json j = good;
    c.edit(j);
    WriteJson(j);
    absl::Status s = Load();
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << c.what << ": " << s;
    EXPECT_THAT(s.message(), HasSubstr("observation_classifier.json")) << c.what;
    EXPECT_THAT(s.message(), HasSubstr(c.key)) << c.what;
  }
  WriteJson(good);
  EXPECT_TRUE(Load().ok());
}

}  // namespace
}  // namespace rubi::aor
