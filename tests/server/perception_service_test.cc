// rubi.v1.Perception AnalyzeFrame against an in-process rubid on
// 127.0.0.1:0: real face-api weights on the face-api demo photos, every bad
// input with its exact status code and message, the daemon serving after
// each, metrics, and the privacy rule (no files besides the database unless
// privacy.store_thumbnails).
#include <chrono>
#include <cmath>
#include <set>

#include "absl/strings/str_format.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/server/face_test_util.h"

namespace rubi::testing {
namespace {

using ::testing::HasSubstr;

class PerceptionTest : public SharedFaceServerTest {
 protected:
  void SetUp() override {
    SharedFaceServerTest::SetUp();
    if (!Ready()) return;
    stub_ = v1::Perception::NewStub(Channel(server_->port()));
  }

  grpc::Status Analyze(const v1::Frame& frame, v1::FrameAnalysis* out) {
    grpc::ClientContext ctx;
    SetDeadline(&ctx, 30);
    return stub_->AnalyzeFrame(&ctx, frame, out);
  }

  // A frame the daemon must answer OK (no faces in a flat image).
  void ExpectStillServing() {
    v1::FrameAnalysis out;
    grpc::Status s =
        Analyze(MakeFrame(Raw(cv::Mat(48, 64, CV_8UC3, cv::Scalar(90, 90, 90)))), &out);
    EXPECT_TRUE(s.ok()) << s.error_message();
    EXPECT_EQ(out.width(), 64u);
    EXPECT_EQ(out.height(), 48u);
  }

  void ExpectError(const v1::Frame& frame, grpc::StatusCode code, const std::string& substring) {
    v1::FrameAnalysis out;
    grpc::Status s = Analyze(frame, &out);
    EXPECT_EQ(s.error_code(), code) << s.error_message();
    EXPECT_THAT(s.error_message(), HasSubstr(substring));
    ExpectStillServing();
  }

  std::unique_ptr<v1::Perception::Stub> stub_;
};

TEST_F(PerceptionTest, DemoPhotoFacesHaveSevenChannelsSummingToOne) {
  std::string jpeg = ReadFile(DemoDir() / "sample1.jpg");
  cv::Mat decoded = cv::imread((DemoDir() / "sample1.jpg").string());
  v1::Frame frame = MakeFrame(Encoded(jpeg), "room-demo", 42);
  v1::FrameAnalysis out;
  grpc::Status s = Analyze(frame, &out);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(out.sequence(), 42u);
  EXPECT_EQ(out.camera_id(), "cam0");
  EXPECT_EQ(out.width(), static_cast<uint32_t>(decoded.cols));
  EXPECT_EQ(out.height(), static_cast<uint32_t>(decoded.rows));
  ASSERT_GE(out.faces_size(), 1);
  std::set<std::string> sightings;
  for (const v1::FaceAnalysis& f : out.faces()) {
    const v1::Expressions& e = f.expressions();
    float channels[7] = {e.anger(),   e.disgust(),  e.fear(),   e.joy(),
                         e.sadness(), e.surprise(), e.neutral()};
    float sum = 0;
    for (float c : channels) {
      EXPECT_GE(c, 0.0f);
      EXPECT_LE(c, 1.0f);
      sum += c;
    }
    EXPECT_NEAR(sum, 1.0f, 1e-4);
    EXPECT_EQ(f.landmarks_size(), 68);
    EXPECT_GT(f.box().width(), 0);
    EXPECT_GE(f.box().x(), -f.box().width());
    EXPECT_LE(f.box().x() + f.box().width(), decoded.cols + f.box().width());
    // Nobody is enrolled in room-demo: unknown, and sure of it.
    EXPECT_FALSE(f.identity().known());
    EXPECT_EQ(f.identity().person_id(), "");
    EXPECT_FLOAT_EQ(f.identity().confidence(), 1.0f);
    EXPECT_THAT(f.sighting_id(), ::testing::StartsWith("s_"));
    sightings.insert(f.sighting_id());
  }
  EXPECT_EQ(sightings.size(), static_cast<size_t>(out.faces_size()));
  EXPECT_GT(out.timings().total_ms(), 0);
  EXPECT_GT(out.timings().detect_ms(), 0);

  // Each face is a durable sighting carrying the frame's metadata.
  auto id = server::ParseSightingId(out.faces(0).sighting_id(), "sighting_id");
  ASSERT_TRUE(id.ok());
  auto rec = server_->data_store().GetSighting(*id);
  ASSERT_TRUE(rec.ok()) << rec.status();
  EXPECT_EQ(rec->classroom, "room-demo");
  EXPECT_EQ(rec->robot, "rubi-1");
  EXPECT_EQ(rec->camera, "cam0");
  EXPECT_FALSE(rec->person_id.has_value());
  EXPECT_FLOAT_EQ(rec->expressions[3], out.faces(0).expressions().joy());
  EXPECT_FLOAT_EQ(rec->box[2], out.faces(0).box().width());
  EXPECT_TRUE(rec->feature.empty()) << "an unknown face's descriptor is kept only with "
                                       "faces.cluster_unknown";
  EXPECT_TRUE(rec->thumbnail.empty()) << "thumbnails are off by default";

  std::string metrics = server_->metrics().Scrape();
  EXPECT_THAT(metrics, HasSubstr("rubi_frames_total{outcome=\"ok\"}"));
  EXPECT_THAT(metrics, HasSubstr("rubi_frame_stage_seconds_count{stage=\"detect\"}"));
  EXPECT_THAT(metrics, HasSubstr("rubi_faces_total"));
}

TEST_F(PerceptionTest, RawFramesMatchEncoded) {
  cv::Mat bgr = cv::imread((DemoDir() / "sample2.jpg").string());
  v1::FrameAnalysis a, b;
  ASSERT_TRUE(Analyze(MakeFrame(Raw(bgr)), &a).ok());
  ASSERT_TRUE(Analyze(MakeFrame(Encoded(ReadFile(DemoDir() / "sample2.jpg"))), &b).ok());
  ASSERT_EQ(a.faces_size(), b.faces_size());
  for (int i = 0; i < a.faces_size(); ++i) {
    EXPECT_NEAR(a.faces(i).box().x(), b.faces(i).box().x(), 1e-3);
  }
}

TEST_F(PerceptionTest, CorruptJpegIsInvalidArgument) {
  // SOI, an APP0 segment, then bytes where the next marker must be.
  std::string bad("\xFF\xD8\xFF\xE0\x00\x04\x00\x00\x12\x34\x56\x78\xFF\xD9", 14);
  ExpectError(MakeFrame(Encoded(bad)), grpc::StatusCode::INVALID_ARGUMENT,
              "frame.image.encoded: JPEG is corrupt: expected a marker (0xFF) at byte 8, found "
              "0x12");
  // Start-of-scan before any frame header.
  std::string no_sof("\xFF\xD8\xFF\xDA\x00\x02\xFF\xD9", 8);
  ExpectError(MakeFrame(Encoded(no_sof)), grpc::StatusCode::INVALID_ARGUMENT,
              "marker 0xDA before any frame header");
}

TEST_F(PerceptionTest, TruncatedJpegIsInvalidArgument) {
  std::string jpeg = ReadFile(DemoDir() / "sample1.jpg");
  std::string half = jpeg.substr(0, jpeg.size() / 2);
  ExpectError(MakeFrame(Encoded(half)), grpc::StatusCode::INVALID_ARGUMENT,
              absl::StrFormat("JPEG is truncated: it does not end with the end-of-image marker "
                              "FFD9 (%d bytes received)",
                              half.size()));
  // Cut inside the header too.
  ExpectError(MakeFrame(Encoded(jpeg.substr(0, 5))), grpc::StatusCode::INVALID_ARGUMENT,
              "JPEG is truncated");
}

TEST_F(PerceptionTest, TruncatedPngIsInvalidArgument) {
  std::vector<uchar> png;
  cv::imencode(".png", cv::Mat(20, 30, CV_8UC3, cv::Scalar(1, 2, 3)), png);
  std::string bytes(png.begin(), png.end() - 20);
  ExpectError(MakeFrame(Encoded(bytes)), grpc::StatusCode::INVALID_ARGUMENT,
              "PNG is truncated: it does not end with the IEND chunk");
}

TEST_F(PerceptionTest, ZeroSizeIsInvalidArgument) {
  ExpectError(MakeFrame(Encoded("")), grpc::StatusCode::INVALID_ARGUMENT,
              "frame.image.encoded is empty (0 bytes)");
  ExpectError(MakeFrame(v1::Image()), grpc::StatusCode::INVALID_ARGUMENT,
              "frame.image is empty: set encoded (JPEG/PNG bytes) or raw pixels");
  v1::Image raw;
  raw.mutable_raw()->set_format(v1::PIXEL_FORMAT_BGR8);
  ExpectError(MakeFrame(raw), grpc::StatusCode::INVALID_ARGUMENT,
              "frame.image has zero size (0x0)");
  // A JPEG header that claims 0 rows.
  std::string zero("\xFF\xD8\xFF\xC0\x00\x0B\x08\x00\x00\x00\x10\x01\x01\x11\x00\xFF\xD9", 17);
  ExpectError(MakeFrame(Encoded(zero)), grpc::StatusCode::INVALID_ARGUMENT,
              "image header has zero size (16x0)");
}

TEST_F(PerceptionTest, HugeDimensionsRefusedBeforeDecoding) {
  // A complete, tiny JPEG whose frame header claims 60000 x 60000 x 3: decoding
  // it would allocate 10.8 GB.
  std::string bomb(
      "\xFF\xD8\xFF\xC0\x00\x11\x08\xEA\x60\xEA\x60\x03\x01\x22\x00\x02\x11\x01\x03\x11\x01"
      "\xFF\xD9",
      23);
  auto t0 = std::chrono::steady_clock::now();
  ExpectError(MakeFrame(Encoded(bomb)), grpc::StatusCode::RESOURCE_EXHAUSTED,
              "frame.image is 60000x60000 = 3600000000 pixels, above the limit faces.max_pixels "
              "= 16777216");
  EXPECT_LT(std::chrono::steady_clock::now() - t0, std::chrono::seconds(5));
  // The same for a PNG IHDR.
  std::string png(
      "\x89PNG\r\n\x1A\n\x00\x00\x00\x0DIHDR\x00\x00\xEA\x60\x00\x00\xEA\x60\x08\x02"
      "\x00\x00\x00\x00\x00\x00\x00",
      33);
  png += std::string("\x00\x00\x00\x00IEND\xAE\x42\x60\x82", 12);
  ExpectError(MakeFrame(Encoded(png)), grpc::StatusCode::RESOURCE_EXHAUSTED,
              "60000x60000 = 3600000000 pixels");
  // Raw: the limit applies before the byte count is even looked at.
  v1::Image raw;
  raw.mutable_raw()->set_width(60000);
  raw.mutable_raw()->set_height(60000);
  raw.mutable_raw()->set_format(v1::PIXEL_FORMAT_GRAY8);
  ExpectError(MakeFrame(raw), grpc::StatusCode::RESOURCE_EXHAUSTED, "above the limit");
}

TEST_F(PerceptionTest, RawWithWrongBytesOrChannels) {
  v1::Image raw;
  raw.mutable_raw()->set_width(10);
  raw.mutable_raw()->set_height(10);
  raw.mutable_raw()->set_format(v1::PIXEL_FORMAT_BGR8);
  raw.mutable_raw()->set_pixels(std::string(299, '\0'));
  ExpectError(MakeFrame(raw), grpc::StatusCode::INVALID_ARGUMENT,
              "frame.image.raw.pixels has 299 bytes but width 10 x height 10 x 3 channels "
              "(PIXEL_FORMAT_BGR8) = 300");
  // RGBA bytes labelled BGR8.
  raw.mutable_raw()->set_pixels(std::string(400, '\0'));
  ExpectError(MakeFrame(raw), grpc::StatusCode::INVALID_ARGUMENT,
              "(that is 4 channels per pixel, the format PIXEL_FORMAT_BGR8 has 3)");
  raw.mutable_raw()->set_format(v1::PIXEL_FORMAT_UNSPECIFIED);
  ExpectError(MakeFrame(raw), grpc::StatusCode::INVALID_ARGUMENT,
              "frame.image.raw.format 0 is not one of PIXEL_FORMAT_GRAY8");
}

TEST_F(PerceptionTest, CaptureTimeFarOffIsInvalidArgument) {
  v1::Frame f = MakeFrame(Raw(cv::Mat(8, 8, CV_8UC1, cv::Scalar(0))));
  f.mutable_capture_time()->set_seconds(absl::ToUnixSeconds(absl::Now()) - 3600);
  ExpectError(f, grpc::StatusCode::INVALID_ARGUMENT, "behind the daemon's clock");
  f.mutable_capture_time()->set_seconds(absl::ToUnixSeconds(absl::Now()) + 3600);
  ExpectError(f, grpc::StatusCode::INVALID_ARGUMENT, "s ahead of the daemon's clock");
  ExpectError(f, grpc::StatusCode::INVALID_ARGUMENT,
              "the limit is faces.max_clock_skew_seconds = 300");
  // Within the limit is fine.
  f.mutable_capture_time()->set_seconds(absl::ToUnixSeconds(absl::Now()) - 100);
  v1::FrameAnalysis out;
  EXPECT_TRUE(Analyze(f, &out).ok());
}

TEST_F(PerceptionTest, OtherBadFrames) {
  ExpectError(MakeFrame(Encoded("GIF89a....")), grpc::StatusCode::INVALID_ARGUMENT,
              "is neither JPEG (FFD8FF) nor PNG (89504E47...): first bytes 47494638");
  ExpectError(MakeFrame(Raw(cv::Mat(8, 8, CV_8UC1)), ""), grpc::StatusCode::INVALID_ARGUMENT,
              "frame.classroom_id is required");
  std::string metrics = server_->metrics().Scrape();
  EXPECT_THAT(metrics, HasSubstr("rubi_frames_total{outcome=\"invalid_argument\"}"));
  EXPECT_THAT(metrics,
              ::testing::Not(HasSubstr("rubi_frames_total{outcome=\"invalid_argument\"} 0")));
}

// A file store in a fresh directory: after analysing frames with faces the
// directory holds only the database (and its WAL files) - no frame, no crop.
TEST(PerceptionPrivacyTest, NoFilesBesidesTheDatabase) {
  RUBI_SKIP_WITHOUT_FACE_MODELS();
  fs::path models = MakeTempDir("rubi_priv_models_");
  fs::path data = MakeTempDir("rubi_priv_data_");
  for (bool thumbnails : {false, true}) {
    server::Config c = FaceConfig(models, (data / "rubi.db").string());
    c.store_thumbnails = thumbnails;
    auto server = StartFaceServer(c);
    ASSERT_NE(server, nullptr);
    auto stub = v1::Perception::NewStub(Channel(server->port()));
    grpc::ClientContext ctx;
    SetDeadline(&ctx, 30);
    v1::FrameAnalysis out;
    ASSERT_TRUE(
        stub->AnalyzeFrame(&ctx, MakeFrame(Encoded(ReadFile(DemoDir() / "sample1.jpg"))), &out)
            .ok());
    ASSERT_GE(out.faces_size(), 1);
    auto rec = server->data_store().GetSighting(
        *server::ParseSightingId(out.faces(0).sighting_id(), "id"));
    ASSERT_TRUE(rec.ok());
    if (thumbnails) {
      ASSERT_FALSE(rec->thumbnail.empty());
      cv::Mat thumb = cv::imdecode(
          cv::Mat(1, static_cast<int>(rec->thumbnail.size()), CV_8U, rec->thumbnail.data()),
          cv::IMREAD_COLOR);
      EXPECT_LE(std::max(thumb.cols, thumb.rows), 64);
      EXPECT_GT(thumb.cols, 0);
    } else {
      EXPECT_TRUE(rec->thumbnail.empty());
    }
    server.reset();
    std::set<std::string> files;
    for (const auto& e : fs::recursive_directory_iterator(data)) {
      files.insert(e.path().filename().string());
    }
    for (const std::string& f : files) {
      EXPECT_TRUE(f == "rubi.db" || f == "rubi.db-wal" || f == "rubi.db-shm") << f;
    }
    EXPECT_TRUE(files.count("rubi.db"));
  }
  fs::remove_all(models);
  fs::remove_all(data);
}

TEST(PerceptionUnavailableTest, MissingWeightsAnswerFailedPrecondition) {
  fs::path tmp = MakeTempDir("rubi_noweights_");
  server::Config c = FaceConfig(tmp, ":memory:");
  c.faces_enabled = "auto";
  c.faceapi_dir = (tmp / "nothing-here").string();
  auto server = StartFaceServer(c);
  ASSERT_NE(server, nullptr);
  auto stub = v1::Perception::NewStub(Channel(server->port()));
  grpc::ClientContext ctx;
  SetDeadline(&ctx);
  v1::FrameAnalysis out;
  grpc::Status s = stub->AnalyzeFrame(&ctx, MakeFrame(Raw(cv::Mat(8, 8, CV_8UC1))), &out);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(s.error_message(), HasSubstr("face models not installed"));
  EXPECT_THAT(s.error_message(), HasSubstr("run scripts/fetch-face-models.sh"));
  // People still lists (and could delete) without the models.
  auto people = v1::People::NewStub(Channel(server->port()));
  grpc::ClientContext ctx2;
  SetDeadline(&ctx2);
  v1::ListPeopleResponse list;
  EXPECT_TRUE(people->ListPeople(&ctx2, v1::ListPeopleRequest(), &list).ok());
  server.reset();

  // faces.enabled: true makes missing weights a startup error.
  c.faces_enabled = "true";
  std::vector<fs::path> dirs(c.model_dirs.begin(), c.model_dirs.end());
  auto started = server::RubidServer::Start(c, *server::ModelRegistry::Load(dirs));
  EXPECT_EQ(started.status().code(), absl::StatusCode::kFailedPrecondition);
  fs::remove_all(tmp);
}

}  // namespace
}  // namespace rubi::testing
