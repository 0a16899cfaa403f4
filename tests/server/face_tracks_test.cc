// Face tracks through StreamFrames (issue 14, items 2 and 7) against an in-process rubid with
// the face services: a face moving across frames keeps one track_id and settles on its enrolled
// person; People.Relabel with the track relabels all its stored sightings; a stream switching
// camera ids keeps each camera's tracks apart; a frame out of time order is analysed untracked;
// a 16-face frame gets 16 tracks; bad track ids from the client are refused precisely. Skips
// without the face-api weights or ORL under ../shared.
#include <set>
#include <string>
#include <vector>

#include "gtest/gtest.h"
#include "tests/server/face_test_util.h"

namespace rubi {
namespace {

using testing::Channel;
using testing::OrlImage;
using testing::Raw;

class FaceTracksTest : public testing::SharedFaceServerTest {
 protected:
  void SetUp() override {
    SharedFaceServerTest::SetUp();
    if (!Ready()) return;
    if (OrlImage(1, 1).empty()) GTEST_SKIP() << "ORL missing under " << testing::OrlDir();
    perception_ = v1::Perception::NewStub(Channel(server_->port()));
    people_ = v1::People::NewStub(Channel(server_->port()));
    start_ = absl::Now();
  }

  // Enrols ORL subject `s` (images 1-3 as face crops) in `classroom` once per suite.
  std::string Enrol(int s, const std::string& classroom) {
    static std::map<std::pair<int, std::string>, std::string> enrolled;
    auto it = enrolled.find({s, classroom});
    if (it != enrolled.end()) return it->second;
    v1::EnrollPersonRequest req;
    req.set_classroom_id(classroom);
    req.set_name("orl-" + std::to_string(s));
    req.set_role(v1::ROLE_TODDLER);
    for (int i = 1; i <= 3; ++i) {
      auto* im = req.add_images();
      *im->mutable_image() = Raw(OrlImage(s, i));
      im->set_is_face_crop(true);
    }
    grpc::ClientContext ctx;
    v1::Person p;
    grpc::Status st = people_->EnrollPerson(&ctx, req, &p);
    EXPECT_TRUE(st.ok()) << st.error_message();
    enrolled[{s, classroom}] = p.person_id();
    return p.person_id();
  }

  // ORL faces (subject, image) scaled x2 at the given top-left corners of a 640x480 canvas.
  static cv::Mat Canvas(const std::vector<std::tuple<int, int, cv::Point>>& faces,
                        cv::Size size = {640, 480}, double scale = 2.0) {
    cv::Mat canvas(size, CV_8UC1, cv::Scalar::all(128));
    for (const auto& [s, i, at] : faces) {
      cv::Mat face;
      cv::resize(OrlImage(s, i), face, cv::Size(), scale, scale, cv::INTER_CUBIC);
      face.copyTo(canvas(cv::Rect(at, face.size())));
    }
    return canvas;
  }

  v1::Frame At(const cv::Mat& image, double second, const std::string& camera,
               const std::string& classroom) {
    v1::Frame f = testing::MakeFrame(Raw(image), classroom, ++sequence_);
    f.set_camera_id(camera);
    const absl::Time t = start_ + absl::Milliseconds(static_cast<int64_t>(second * 1000));
    f.mutable_capture_time()->set_seconds(absl::ToUnixSeconds(t));
    f.mutable_capture_time()->set_nanos(static_cast<int32_t>(
        absl::ToInt64Nanoseconds(t - absl::FromUnixSeconds(absl::ToUnixSeconds(t)))));
    f.set_drop_policy(v1::DROP_POLICY_WAIT);
    return f;
  }

  // One stream: each frame written and its analysis read before the next.
  std::vector<v1::FrameAnalysis> Stream(const std::vector<v1::Frame>& frames) {
    grpc::ClientContext ctx;
    testing::SetDeadline(&ctx, 120);
    auto stream = perception_->StreamFrames(&ctx);
    std::vector<v1::FrameAnalysis> got;
    for (const v1::Frame& f : frames) {
      EXPECT_TRUE(stream->Write(f));
      v1::FrameAnalysis a;
      EXPECT_TRUE(stream->Read(&a));
      EXPECT_FALSE(a.has_error()) << a.error().message();
      got.push_back(a);
    }
    stream->WritesDone();
    grpc::Status s = stream->Finish();
    EXPECT_TRUE(s.ok()) << s.error_message();
    return got;
  }

  grpc::Status Relabel(const v1::RelabelRequest& req, v1::RelabelResponse* resp) {
    grpc::ClientContext ctx;
    return people_->Relabel(&ctx, req, resp);
  }

  std::unique_ptr<v1::Perception::Stub> perception_;
  std::unique_ptr<v1::People::Stub> people_;
  absl::Time start_;
  uint64_t sequence_ = 0;
};

TEST_F(FaceTracksTest, AMovingFaceKeepsItsTrackAndSettlesOnItsPerson) {
  const std::string person = Enrol(1, "tracks-room");
  std::vector<v1::Frame> frames;
  for (int i = 0; i < 8; ++i) {
    frames.push_back(At(Canvas({{1, 4 + i % 6, cv::Point(100 + 15 * i, 120)}}), 0.2 * i, "cam-a",
                        "tracks-room"));
  }
  auto got = Stream(frames);
  ASSERT_EQ(got.size(), 8u);
  std::set<std::string> tracks;
  for (const auto& a : got) {
    ASSERT_EQ(a.faces_size(), 1);
    tracks.insert(a.faces(0).track_id());
    EXPECT_FALSE(a.faces(0).sighting_id().empty());
  }
  ASSERT_EQ(tracks.size(), 1u);
  const std::string track = *tracks.begin();
  EXPECT_EQ(track.rfind("t_", 0), 0u) << track;
  EXPECT_TRUE(got.back().faces(0).track_confident());
  EXPECT_EQ(got.back().faces(0).identity().person_id(), person);
  // A settled track skips the descriptor on most frames: its identity time drops to ~0.
  EXPECT_LT(got.back().timings().identity_ms(), got.front().timings().identity_ms());

  // The whole track to unknown, and back: every stored sighting follows.
  v1::RelabelRequest req;
  req.set_track_id(track);
  v1::RelabelResponse resp;
  ASSERT_TRUE(Relabel(req, &resp).ok());
  EXPECT_EQ(resp.track_id(), track);
  EXPECT_EQ(resp.previous_person_id(), person);
  EXPECT_EQ(resp.sightings_relabelled(), 8u);
  EXPECT_EQ(resp.sighting_id(), got.front().faces(0).sighting_id());
  req.set_person_id(person);
  ASSERT_TRUE(Relabel(req, &resp).ok());
  EXPECT_EQ(resp.previous_person_id(), "");
  EXPECT_EQ(resp.sightings_relabelled(), 8u);
  ASSERT_TRUE(Relabel(req, &resp).ok());
  EXPECT_EQ(resp.sightings_relabelled(), 0u);
}

TEST_F(FaceTracksTest, CameraSwitchMidStreamKeepsEachCamerasTracks) {
  Enrol(1, "tracks-room");
  std::vector<v1::Frame> frames;
  for (int i = 0; i < 3; ++i) {
    frames.push_back(
        At(Canvas({{1, 4 + i, cv::Point(200 + 10 * i, 100)}}), 0.2 * i, "cam-a", "tracks-room"));
  }
  // The same picture from a "camera" named differently: new tracks.
  frames.push_back(At(Canvas({{1, 7, cv::Point(230, 100)}}), 0.6, "cam-b", "tracks-room"));
  // Back to cam-a within the lost timeout: its track goes on.
  frames.push_back(At(Canvas({{1, 8, cv::Point(240, 100)}}), 0.8, "cam-a", "tracks-room"));
  auto got = Stream(frames);
  ASSERT_EQ(got.size(), 5u);
  for (const auto& a : got) ASSERT_EQ(a.faces_size(), 1);
  const std::string a0 = got[0].faces(0).track_id();
  EXPECT_FALSE(a0.empty());
  EXPECT_EQ(got[1].faces(0).track_id(), a0);
  EXPECT_EQ(got[2].faces(0).track_id(), a0);
  EXPECT_NE(got[3].faces(0).track_id(), a0);
  EXPECT_FALSE(got[3].faces(0).track_id().empty());
  EXPECT_EQ(got[4].faces(0).track_id(), a0);
  EXPECT_EQ(got[3].camera_id(), "cam-b");
}

TEST_F(FaceTracksTest, FrameOutOfTimeOrderIsAnalysedUntracked) {
  Enrol(3, "tracks-room");
  std::vector<v1::Frame> frames;
  for (int i = 0; i < 3; ++i) {
    frames.push_back(At(Canvas({{3, 4 + i, cv::Point(150 + 10 * i, 100)}}), 1.0 + 0.2 * i, "cam-a",
                        "tracks-room"));
  }
  frames.push_back(At(Canvas({{3, 7, cv::Point(180, 100)}}), 0.5, "cam-a", "tracks-room"));
  frames.push_back(At(Canvas({{3, 8, cv::Point(180, 100)}}), 1.6, "cam-a", "tracks-room"));
  auto got = Stream(frames);
  ASSERT_EQ(got.size(), 5u);
  for (const auto& a : got) ASSERT_EQ(a.faces_size(), 1);
  EXPECT_TRUE(got[3].faces(0).track_id().empty());
  EXPECT_FALSE(got[3].faces(0).track_confident());
  EXPECT_FALSE(got[3].faces(0).sighting_id().empty());  // stored all the same
  // Its own frame's identity, not the track's: what the frame alone gets.
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
  v1::FrameAnalysis alone;
  ASSERT_TRUE(perception_->AnalyzeFrame(&ctx, frames[3], &alone).ok());
  ASSERT_EQ(alone.faces_size(), 1);
  EXPECT_EQ(got[3].faces(0).identity().person_id(), alone.faces(0).identity().person_id());
  EXPECT_EQ(got[3].faces(0).identity().known(), alone.faces(0).identity().known());
  EXPECT_EQ(got[4].faces(0).track_id(), got[0].faces(0).track_id());
}

TEST_F(FaceTracksTest, SixteenFacesGetSixteenTracks) {
  // A 4 x 4 grid of ORL faces (subjects 10-25) at their stored size, twice (0.2 s apart).
  std::vector<v1::Frame> frames;
  for (int f = 0; f < 2; ++f) {
    std::vector<std::tuple<int, int, cv::Point>> grid;
    for (int i = 0; i < 16; ++i) {
      grid.emplace_back(10 + i, 1, cv::Point(20 + 150 * (i % 4), 20 + 150 * (i / 4)));
    }
    frames.push_back(At(Canvas(grid, {640, 640}, 1.0), 0.2 * f, "cam-a", "tracks-grid"));
  }
  auto got = Stream(frames);
  ASSERT_EQ(got.size(), 2u);
  ASSERT_EQ(got[0].faces_size(), 16);
  ASSERT_EQ(got[1].faces_size(), 16);
  std::set<std::string> first, second;
  for (const auto& fa : got[0].faces()) first.insert(fa.track_id());
  for (const auto& fa : got[1].faces()) second.insert(fa.track_id());
  EXPECT_EQ(first.size(), 16u);
  EXPECT_FALSE(first.contains(""));
  EXPECT_EQ(first, second);
}

TEST_F(FaceTracksTest, BadTrackIdsAreRefused) {
  v1::RelabelRequest req;
  v1::RelabelResponse resp;
  for (const char* bad : {"t_", "t_abc", "t_0", "t_-3", "t_4611686018427387904", "s_5", "x"}) {
    req.set_track_id(bad);
    grpc::Status s = Relabel(req, &resp);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << bad;
    EXPECT_NE(s.error_message().find("track_id"), std::string::npos) << s.error_message();
  }
  req.set_track_id("t_123456789");
  EXPECT_EQ(Relabel(req, &resp).error_code(), grpc::StatusCode::NOT_FOUND);
  req.set_sighting_id("s_1");
  grpc::Status both = Relabel(req, &resp);
  EXPECT_EQ(both.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(both.error_message().find("exactly one"), std::string::npos);
  req.Clear();
  grpc::Status neither = Relabel(req, &resp);
  EXPECT_EQ(neither.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(neither.error_message().find("track_id"), std::string::npos);
  req.set_track_id(std::string(300, '7'));
  EXPECT_EQ(Relabel(req, &resp).error_code(), grpc::StatusCode::INVALID_ARGUMENT);
}

TEST_F(FaceTracksTest, TrackRelabelToAPersonOfAnotherClassroomIsRefused) {
  const std::string here = Enrol(4, "tracks-room");
  const std::string elsewhere = Enrol(5, "tracks-other-room");
  std::vector<v1::Frame> frames;
  for (int i = 0; i < 2; ++i) {
    frames.push_back(
        At(Canvas({{4, 4 + i, cv::Point(150 + 10 * i, 100)}}), 0.2 * i, "cam-a", "tracks-room"));
  }
  auto got = Stream(frames);
  ASSERT_EQ(got.size(), 2u);
  ASSERT_EQ(got[1].faces_size(), 1);
  v1::RelabelRequest req;
  req.set_track_id(got[1].faces(0).track_id());
  req.set_person_id(elsewhere);
  v1::RelabelResponse resp;
  EXPECT_EQ(Relabel(req, &resp).error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  req.set_person_id(here);
  EXPECT_TRUE(Relabel(req, &resp).ok());
}

}  // namespace
}  // namespace rubi
