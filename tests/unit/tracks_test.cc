// Belief-track CSV: round trip, errors that name file and line, nearest-frame
// action simulation.
#include "models/aor/tracks.h"

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace rubi::aor {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

class TracksTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("tracks_test_" + std::to_string(getpid()));
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path Write(const std::string& name, const std::string& text) {
    fs::path p = dir_ / name;
    std::ofstream(p) << text;
    return p;
  }
  fs::path dir_;
  const std::vector<std::string> labels_ = {"duck", "frog", "owl"};
};

BeliefTrack Track(std::string id, int label, Arm arm, std::vector<double> angles) {
  BeliefTrack t{std::move(id), label, arm, {}};
  for (double a : angles) t.frames.push_back({a, {0.2f, 0.3f, 0.5f}});
  return t;
}

TEST_F(TracksTest, RoundTripKeepsEveryValueExactly) {
  BeliefTrack a = Track("a", 2, Arm::kLeft, {0.0, 0.1, 3.141592653589793});
  a.frames[1].belief = {1.0f / 3.0f, 0.123456789f, 1e-7f};
  BeliefTrack b = Track("b", 0, Arm::kRight, {1.25});
  const fs::path p = dir_ / "t.csv";
  ASSERT_TRUE(WriteBeliefTracks(p, labels_, {a, b}).ok());
  auto read = ReadBeliefTracks(p, labels_);
  ASSERT_TRUE(read.ok()) << read.status();
  ASSERT_EQ(read->size(), 2u);
  const BeliefTrack& ra = (*read)[0];
  EXPECT_EQ(ra.id, "a");
  EXPECT_EQ(ra.label, 2);
  EXPECT_EQ(ra.arm, Arm::kLeft);
  ASSERT_EQ(ra.frames.size(), 3u);
  EXPECT_EQ(ra.frames[2].angle, 3.141592653589793);
  EXPECT_EQ(ra.frames[1].belief, a.frames[1].belief);  // bit-exact floats
  EXPECT_EQ((*read)[1].arm, Arm::kRight);
  EXPECT_EQ((*read)[1].frames[0].angle, 1.25);
}

TEST_F(TracksTest, ReaderSortsFramesByAngle) {
  const fs::path p = Write("s.csv",
                           "track,label,arm,angle,p0,p1,p2\n"
                           "t,frog,right,2.0,0,1,0\n"
                           "t,frog,right,0.5,1,0,0\n");
  auto read = ReadBeliefTracks(p, labels_);
  ASSERT_TRUE(read.ok()) << read.status();
  ASSERT_EQ((*read)[0].frames.size(), 2u);
  EXPECT_EQ((*read)[0].frames[0].angle, 0.5);
  EXPECT_EQ((*read)[0].frames[0].belief[0], 1.0f);
}

TEST_F(TracksTest, ErrorsNameFileAndLine) {
  struct Case {
    std::string body, message;
  };
  const std::string header = "track,label,arm,angle,p0,p1,p2\n";
  const Case cases[] = {
      {header + "t,frog,right,0.1,0.2,0.3,0.5\nt,zebra,right,0.2,0.2,0.3,0.5\n",
       ":3: unknown label 'zebra'"},
      {header + "t,frog,up,0.1,0.2,0.3,0.5\n", ":2: arm is 'up', expected left or right"},
      {header + "t,frog,left,x,0.2,0.3,0.5\n", ":2: angle 'x' is not a finite number"},
      {header + "t,frog,left,0.1,0.2,-0.3,0.5\n", ":2: p1 = '-0.3'"},
      {header + "t,frog,left,0.1,0.2,nan,0.5\n", ":2: p1 = 'nan'"},
      {header + "t,frog,left,0.1,0.2,0.3\n", ":2: has 6 columns, header has 7"},
      {header + "t,frog,left,0.1,1,0,0\nt,owl,left,0.2,1,0,0\n",
       ":3: track 't' changes label or arm"},
      {header + "t,frog,left,0.1,1,0,0\nu,owl,left,0.2,1,0,0\nt,frog,left,0.3,1,0,0\n",
       ":4: rows of track 't' are not contiguous"},
      {"track,label,arm,angle,p0,p1\n", ":1: header has 2 belief columns but the model has 3"},
      {"track,label,arm,angle,p0,p2,p1\n", ":1: belief column 6 is 'p2', expected p1"},
      {"# only a comment\n", ":1: no header line"},
  };
  int i = 0;
  for (const Case& c : cases) {
    const fs::path p = Write("bad" + std::to_string(i++) + ".csv", c.body);
    auto read = ReadBeliefTracks(p, labels_);
    ASSERT_FALSE(read.ok()) << c.body;
    EXPECT_EQ(read.status().code(), absl::StatusCode::kInvalidArgument) << c.body;
    EXPECT_THAT(std::string(read.status().message()), HasSubstr(p.string() + c.message));
  }
}

TEST_F(TracksTest, MissingFileIsNotFound) {
  auto read = ReadBeliefTracks(dir_ / "absent.csv", labels_);
  EXPECT_EQ(read.status().code(), absl::StatusCode::kNotFound);
}

TEST_F(TracksTest, WriteRejectsBadTracks) {
  BeliefTrack t = Track("x,y", 0, Arm::kLeft, {0.1});
  EXPECT_EQ(WriteBeliefTracks(dir_ / "w.csv", labels_, {t}).code(),
            absl::StatusCode::kInvalidArgument);
  t = Track("x", 3, Arm::kLeft, {0.1});
  EXPECT_EQ(WriteBeliefTracks(dir_ / "w.csv", labels_, {t}).code(),
            absl::StatusCode::kInvalidArgument);
  t = Track("x", 0, Arm::kLeft, {0.1});
  t.frames[0].belief = {1.0f};
  EXPECT_EQ(WriteBeliefTracks(dir_ / "w.csv", labels_, {t}).code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(BeliefTrack, NearestFrameAndObserve) {
  BeliefTrack t = Track("t", 0, Arm::kRight, {0.0, 1.0, 2.0});
  t.frames[2].belief = {0.0f, 0.0f, 1.0f};
  EXPECT_EQ(t.NearestFrame(-5.0), 0u);  // below the range: first frame
  EXPECT_EQ(t.NearestFrame(0.49), 0u);
  EXPECT_EQ(t.NearestFrame(0.5), 0u);  // tie goes to the lower angle
  EXPECT_EQ(t.NearestFrame(0.51), 1u);
  EXPECT_EQ(t.NearestFrame(1.0), 1u);
  EXPECT_EQ(t.NearestFrame(1.7), 2u);
  EXPECT_EQ(t.NearestFrame(9.0), 2u);  // above the range: last frame
  EXPECT_EQ(t.Observe(1.9).belief[2], 1.0f);
  BeliefTrack one = Track("one", 0, Arm::kRight, {0.7});
  EXPECT_EQ(one.NearestFrame(0.0), 0u);
}

}  // namespace
}  // namespace rubi::aor
