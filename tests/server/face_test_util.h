// Helpers for the face service tests: where the face-api weights, demo photos
// and ORL/Yale live; an in-process RubidServer with the face services on
// 127.0.0.1:0 (":memory:" or a file store); Frame / image builders.
#ifndef RUBI_TESTS_SERVER_FACE_TEST_UTIL_H_
#define RUBI_TESTS_SERVER_FACE_TEST_UTIL_H_

#include <filesystem>
#include <fstream>
#include <memory>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "rubi/v1/people.grpc.pb.h"
#include "rubi/v1/perception.grpc.pb.h"
#include "server/config.h"
#include "server/model_registry.h"
#include "server/rubid_server.h"
#include "tests/server/rubid_test_util.h"

namespace rubi::testing {

// The repository root, from this header's path (tests/server/...).
inline fs::path RepoRoot() { return fs::path(__FILE__).parent_path().parent_path().parent_path(); }
inline fs::path FaceApiDir() { return RepoRoot() / "var/models/face-api"; }
inline fs::path DemoDir() { return RepoRoot() / "var/models/face-api-demo"; }
inline fs::path OrlDir() { return fs::path(RUBI_SHARED_DIR) / "data/faces/orl"; }

inline bool HaveFaceModels() {
  return fs::exists(FaceApiDir() / "face_landmark_68_model-weights_manifest.json") &&
         fs::exists(DemoDir() / "sample1.jpg");
}
#define RUBI_SKIP_WITHOUT_FACE_MODELS()                                            \
  if (!::rubi::testing::HaveFaceModels())                                          \
  GTEST_SKIP() << "face-api weights or demo photos missing under var/models; run " \
                  "scripts/fetch-face-models.sh"

inline std::string ReadFile(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

inline server::Config FaceConfig(const fs::path& tmp, const std::string& store_path) {
  server::Config c;
  c.listen = "127.0.0.1:0";
  c.metrics_listen = "";
  c.log_level = "warn";
  c.model_dirs = {WriteTestModel(tmp).string()};
  c.faces_enabled = "true";
  c.faceapi_dir = FaceApiDir().string();
  c.face_workers = 2;
  c.store_path = store_path;
  c.shutdown_grace_seconds = 1;
  return c;
}

inline std::unique_ptr<server::RubidServer> StartFaceServer(const server::Config& c) {
  std::vector<fs::path> dirs(c.model_dirs.begin(), c.model_dirs.end());
  auto models = server::ModelRegistry::Load(dirs);
  EXPECT_TRUE(models.ok()) << models.status();
  if (!models.ok()) return nullptr;
  auto s = server::RubidServer::Start(c, *std::move(models));
  EXPECT_TRUE(s.ok()) << s.status();
  return s.ok() ? *std::move(s) : nullptr;
}

// One in-process, face-enabled rubid (in-memory store) shared by the tests of
// a suite: building the nets takes about a second. SetUp skips every test
// when the face-api weights are absent; derived SetUps return early then.
class SharedFaceServerTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    StartSuiteServer([](server::Config&) {});
  }
  // For suites whose server needs other settings: `adjust` edits the default
  // face configuration before the start.
  template <typename Adjust>
  static void StartSuiteServer(Adjust adjust) {
    if (!HaveFaceModels()) return;
    tmp_ = new fs::path(MakeTempDir("rubi_faces_"));
    server::Config c = FaceConfig(*tmp_, ":memory:");
    adjust(c);
    server_ = StartFaceServer(c).release();
  }
  static void TearDownTestSuite() {
    delete server_;
    server_ = nullptr;
    if (tmp_) fs::remove_all(*tmp_);
    delete tmp_;
    tmp_ = nullptr;
  }
  void SetUp() override {
    RUBI_SKIP_WITHOUT_FACE_MODELS();
    ASSERT_NE(server_, nullptr);
  }
  bool Ready() const { return !IsSkipped() && !HasFatalFailure(); }

  static inline fs::path* tmp_ = nullptr;
  static inline server::RubidServer* server_ = nullptr;
};

inline std::shared_ptr<grpc::Channel> Channel(int port) {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(64 << 20);
  args.SetMaxSendMessageSize(64 << 20);
  return grpc::CreateCustomChannel("127.0.0.1:" + std::to_string(port),
                                   grpc::InsecureChannelCredentials(), args);
}

inline v1::Image Encoded(std::string bytes) {
  v1::Image img;
  img.set_encoded(std::move(bytes));
  return img;
}

inline v1::Image Raw(const cv::Mat& m) {
  v1::Image img;
  v1::RawImage* raw = img.mutable_raw();
  raw->set_width(static_cast<uint32_t>(m.cols));
  raw->set_height(static_cast<uint32_t>(m.rows));
  raw->set_format(m.channels() == 1 ? v1::PIXEL_FORMAT_GRAY8 : v1::PIXEL_FORMAT_BGR8);
  cv::Mat c = m.isContinuous() ? m : m.clone();
  raw->set_pixels(std::string(reinterpret_cast<const char*>(c.data), c.total() * c.elemSize()));
  return img;
}

inline v1::Frame MakeFrame(v1::Image image, const std::string& classroom = "room1",
                           uint64_t sequence = 0) {
  v1::Frame f;
  *f.mutable_image() = std::move(image);
  f.set_classroom_id(classroom);
  f.set_camera_id("cam0");
  f.set_robot_id("rubi-1");
  f.set_sequence(sequence);
  absl::Time now = absl::Now();
  f.mutable_capture_time()->set_seconds(absl::ToUnixSeconds(now));
  return f;
}

// An ORL crop (s<person>/<index>.pgm), grey.
inline cv::Mat OrlImage(int person, int index) {
  return cv::imread(
      (OrlDir() / ("s" + std::to_string(person)) / (std::to_string(index) + ".pgm")).string(),
      cv::IMREAD_GRAYSCALE);
}

// The crop centred on a mid-grey canvas three times its size, so a detector
// sees a face at a natural scale with context around it.
inline cv::Mat InCanvas(const cv::Mat& crop) {
  cv::Mat canvas(crop.rows * 3, crop.cols * 3, crop.type(), cv::Scalar::all(128));
  crop.copyTo(canvas(cv::Rect(crop.cols, crop.rows, crop.cols, crop.rows)));
  return canvas;
}

}  // namespace rubi::testing

#endif  // RUBI_TESTS_SERVER_FACE_TEST_UTIL_H_
