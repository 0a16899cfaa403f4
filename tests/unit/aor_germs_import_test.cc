// The GERMS-layout importer (models/aor_learn/germs.h) on a small synthetic
// tree written here: the assumed layout imported exactly, and every bad input
// rejected with the right code and a message naming file and line.
#include <filesystem>
#include <fstream>
#include <numbers>
#include <sstream>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "models/aor_learn/dataset.h"
#include "models/aor_learn/germs.h"
#include "opencv2/imgcodecs.hpp"

namespace rubi::aor::learn {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

constexpr char kHeader[] = "frame,wrist_angle,x,y,w,h\n";

class GermsImportTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = fs::temp_directory_path() /
            ("rubi_germs_" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()) +
             "_" + ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(root_);
    germs_ = root_ / "germs";
    // Left arm raw angles span 10..40 (mapped onto [0, pi]); right arm 0..2.
    Write("train.txt", "# GERMS training session\nleft/a0 duck\nright/a1 duck\n\nleft/b0 frog\n");
    Write("test.txt", "left/t0 duck\nright/t1 frog\n");
    Track("left/a0", std::string(kHeader) + "2,40,4,6,20,10\n0,10,4,6,20,10\n1,25,4,6,20,10\n");
    Track("right/a1", std::string(kHeader) + "0,0,0,0,64,48\n1,2,0,0,64,48\n");
    Track("left/b0", std::string(kHeader) + "0,20,1,1,8,8\n1,30,1,1,8,8\n");
    Track("left/t0", std::string(kHeader) + "0,15,2,2,9,9\n1,35,2,2,9,9\n");
    Track("right/t1", std::string(kHeader) + "0,0.5,2,2,9,9\n1,1.5,2,2,9,9\n");
    opts_.germs_dir = germs_;
    opts_.out_dir = root_ / "out";
  }
  void TearDown() override { fs::remove_all(root_); }
  void Write(const std::string& rel, const std::string& text) {
    fs::create_directories((germs_ / rel).parent_path());
    std::ofstream(germs_ / rel) << text;
  }
  // Annotations plus one 64 x 48 image per row (frame index = first field).
  void Track(const std::string& rel, const std::string& csv) {
    Write(rel + "/annotations.csv", csv);
    fs::create_directories(germs_ / rel / "frames");
    std::istringstream in(csv);
    std::string line;
    std::getline(in, line);  // header
    while (std::getline(in, line)) {
      const int frame = std::stoi(line.substr(0, line.find(',')));
      cv::Mat img(48, 64, CV_8UC3, cv::Scalar(30 * frame, 100, 200));
      char name[32];
      std::snprintf(name, sizeof name, "frames/%06d.png", frame);
      cv::imwrite((germs_ / rel / name).string(), img);
    }
  }
  absl::Status Import() { return ImportGerms(opts_).status(); }
  void ExpectError(absl::StatusCode code, const std::string& where, const std::string& what) {
    const absl::Status st = Import();
    EXPECT_EQ(st.code(), code) << st;
    EXPECT_THAT(st.message(), HasSubstr(where)) << st;
    EXPECT_THAT(st.message(), HasSubstr(what)) << st;
  }
  fs::path root_, germs_;
  GermsImportOptions opts_;
};

TEST_F(GermsImportTest, ImportsTheAssumedLayout) {
  auto ds = ImportGerms(opts_);
  ASSERT_TRUE(ds.ok()) << ds.status();
  EXPECT_EQ(ds->labels, (std::vector<std::string>{"duck", "frog"}));  // order of train.txt
  ASSERT_EQ(ds->tracks.size(), 5u);
  const ImageTrack& a0 = ds->tracks[0];
  EXPECT_EQ(a0.id, "left/a0");
  EXPECT_EQ(a0.arm, Arm::kLeft);
  EXPECT_EQ(a0.split, Split::kTrain);
  EXPECT_EQ(a0.label, 0);
  ASSERT_EQ(a0.frames.size(), 3u);
  // Left arm raw range [10, 40] -> [0, pi]: 10 -> 0, 25 -> pi/2, 40 -> pi.
  EXPECT_DOUBLE_EQ(a0.frames[0].angle, 0.0);
  EXPECT_DOUBLE_EQ(a0.frames[1].angle, std::numbers::pi / 2);
  EXPECT_DOUBLE_EQ(a0.frames[2].angle, std::numbers::pi);
  EXPECT_EQ(*a0.frames[0].bbox, cv::Rect(4, 6, 20, 10));
  // Right arm raw range [0, 2]: t1's 0.5 -> pi/4.
  EXPECT_DOUBLE_EQ(ds->tracks[4].frames[0].angle, std::numbers::pi / 4);
  EXPECT_EQ(ds->tracks[4].split, Split::kTest);
  EXPECT_EQ(ds->tracks[4].label, 1);
  // Images are referenced in place (paths relative to the output directory).
  EXPECT_EQ(fs::weakly_canonical(ds->ImagePath(a0.frames[2])),
            fs::weakly_canonical(germs_ / "left/a0/frames/000002.png"));
  auto back = ReadTrackDataset(opts_.out_dir);  // images decodable through the written paths
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->tracks[0].frames[1].angle, a0.frames[1].angle);
}

TEST_F(GermsImportTest, FrameStepAndDownscaledCopies) {
  opts_.frame_step = 2;  // a0 keeps frames 0 and 2; the 2-frame tracks keep one...
  ExpectError(absl::StatusCode::kInvalidArgument, "right/a1/annotations.csv",
              "one frame after --frame-step; actions need at least two");
  opts_.frame_step = 1;
  opts_.max_side = 32;  // 64 x 48 -> 32 x 24, boxes halved
  auto ds = ImportGerms(opts_);
  ASSERT_TRUE(ds.ok()) << ds.status();
  const ImageFrame& f = ds->tracks[0].frames[0];
  EXPECT_EQ(f.image, "img/left_a0_000000.png");
  EXPECT_EQ(*f.bbox, cv::Rect(2, 3, 10, 5));
  cv::Mat img = cv::imread((opts_.out_dir / f.image).string());
  EXPECT_EQ(img.size(), cv::Size(32, 24));
  EXPECT_EQ(*ds->tracks[1].frames[0].bbox, cv::Rect(0, 0, 32, 24));
}

TEST_F(GermsImportTest, MissingImage) {
  fs::remove(germs_ / "left/a0/frames/000001.png");
  ExpectError(absl::StatusCode::kNotFound,
              "left/a0/annotations.csv:4:", "image for frame 1 missing");
}

TEST_F(GermsImportTest, CorruptImage) {
  std::ofstream(germs_ / "left/b0/frames/000001.png") << "not a png";
  ExpectError(absl::StatusCode::kDataLoss, "left/b0/annotations.csv:3:", "corrupt or not an image");
}

TEST_F(GermsImportTest, MissingAnnotationColumn) {
  Track("left/b0", "frame,x,y,w,h\n0,1,1,8,8\n1,1,1,8,8\n");
  ExpectError(absl::StatusCode::kInvalidArgument, "left/b0/annotations.csv:1:",
              "missing column 'wrist_angle' (header has: frame,x,y,w,h)");
}

TEST_F(GermsImportTest, PartialBoundingBox) {
  Track("left/b0", "frame,wrist_angle,x,y\n0,20,1,1\n1,30,1,1\n");
  ExpectError(absl::StatusCode::kInvalidArgument,
              "left/b0/annotations.csv:1:", "bounding box needs all of x, y, w, h");
}

TEST_F(GermsImportTest, EmptyTrack) {
  Track("left/b0", kHeader);
  ExpectError(absl::StatusCode::kInvalidArgument,
              "left/b0/annotations.csv (track listed at train.txt:5)", "no frames");
}

TEST_F(GermsImportTest, OneFrameTrack) {
  Track("left/t0", std::string(kHeader) + "0,15,2,2,9,9\n");
  ExpectError(absl::StatusCode::kInvalidArgument,
              "left/t0/annotations.csv (track listed at test.txt:1)",
              "one frame; actions need at least two");
}

TEST_F(GermsImportTest, NanAngle) {
  Track("left/a0", std::string(kHeader) + "0,10,4,6,20,10\n1,nan,4,6,20,10\n");
  ExpectError(absl::StatusCode::kInvalidArgument,
              "left/a0/annotations.csv:3:", "wrist_angle 'nan' is not a finite number");
}

TEST_F(GermsImportTest, RowShapeFrameIndexAndBoxErrors) {
  Track("left/a0", std::string(kHeader) + "0,10,4,6,20\n");
  ExpectError(absl::StatusCode::kInvalidArgument,
              "left/a0/annotations.csv:2:", "5 fields, the header has 6");
  Track("left/a0", std::string(kHeader) + "0,10,4,6,20,10\n0,20,4,6,20,10\n");
  ExpectError(absl::StatusCode::kInvalidArgument,
              "left/a0/annotations.csv:3:", "frame 0 repeats line 2");
  Track("left/a0", std::string(kHeader) + "0,10,4,6,20,10\n1.5,20,4,6,20,10\n");
  ExpectError(absl::StatusCode::kInvalidArgument,
              "left/a0/annotations.csv:3:", "frame '1.5' is not an integer >= 0");
  Track("left/a0", std::string(kHeader) + "0,10,4,6,0,10\n1,20,4,6,20,10\n");
  ExpectError(absl::StatusCode::kInvalidArgument, "left/a0/annotations.csv:2:", "has no area");
  Track("left/a0", std::string(kHeader) + "0,10,50,6,20,10\n1,20,4,6,20,10\n");
  ExpectError(absl::StatusCode::kInvalidArgument,
              "left/a0/annotations.csv:2:", "lies outside the 64x48 image");
}

TEST_F(GermsImportTest, ListErrors) {
  Write("train.txt", "left/a0 duck\nleft/b0\n");
  ExpectError(absl::StatusCode::kInvalidArgument,
              "train.txt:2:", "expected \"<arm>/<track> <label>\", got 1 fields");
  Write("train.txt", "up/a0 duck\n");
  ExpectError(absl::StatusCode::kInvalidArgument,
              "train.txt:1:", "track 'up/a0' must be left/<name> or right/<name>");
  Write("train.txt", "left/a0 duck\nleft/b0 frog\nleft/a0 duck\n");
  ExpectError(absl::StatusCode::kInvalidArgument, "train.txt:3:", "track 'left/a0' listed twice");
  Write("train.txt", "left/a0 duck\nleft/b0 frog\n");
  Write("test.txt", "left/t0 zebra\n");
  ExpectError(absl::StatusCode::kInvalidArgument,
              "test.txt:1:", "label 'zebra' has no track in train.txt");
  Write("test.txt", "left/missing duck\n");
  ExpectError(absl::StatusCode::kNotFound, "left/missing/annotations.csv",
              "annotation file missing (track left/missing, listed at test.txt:1)");
  fs::remove(germs_ / "test.txt");
  ExpectError(absl::StatusCode::kNotFound, "test.txt", "cannot open");
}

}  // namespace
}  // namespace rubi::aor::learn
