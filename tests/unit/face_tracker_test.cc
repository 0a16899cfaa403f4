// FaceTracker (models/faces/tracker.h) on synthetic faces: boxes with 68 landmarks laid out in
// the box, moved frame by frame; identities given as the pipeline would give them.
#include <set>

#include "gtest/gtest.h"
#include "models/faces/tracker.h"

namespace rubi::faces {
namespace {

const absl::Time kT0 = absl::FromUnixSeconds(1700000000);

// A face at (x, y) of side s; `tilt` moves the landmarks within the box (a different pose).
AnalyzedFace Face(float x, float y, float s = 100, float tilt = 0) {
  AnalyzedFace f;
  f.detection.box = cv::Rect2f(x, y, s, s);
  f.detection.score = 0.9f;
  for (int i = 0; i < 68; ++i) {
    const float u = 0.1f + 0.8f * static_cast<float>(i % 9) / 8.0f;
    const float v = 0.1f + 0.8f * static_cast<float>(i / 9) / 7.0f;
    f.landmarks.emplace_back(x + s * (u + tilt * (v - 0.5f)), y + s * v);
  }
  return f;
}

IdentityResult Known(const std::string& person, float confidence = 0.8f) {
  IdentityResult r;
  r.known = true;
  r.person_id = person;
  r.confidence = confidence;
  r.distance = 0.3f;
  r.threshold = 0.5f;
  return r;
}

IdentityResult Unknown(float confidence = 0.6f) {
  IdentityResult r;
  r.confidence = confidence;
  r.distance = 0.7f;
  r.threshold = 0.5f;
  return r;
}

uint64_t Sequential() {
  static uint64_t next = 100;
  return ++next;
}

TEST(FaceTrackerTest, SmoothMotionKeepsOneTrack) {
  FaceTracker tracker({}, Sequential);
  uint64_t id = 0;
  for (int i = 0; i < 20; ++i) {
    std::vector<AnalyzedFace> faces = {Face(10.0f + 12.0f * i, 50)};
    auto a = tracker.Associate(kT0 + absl::Milliseconds(200 * i), faces);
    ASSERT_EQ(a.size(), 1u);
    ASSERT_NE(a[0].track_id, 0u);
    if (i == 0) {
      EXPECT_TRUE(a[0].new_track);
      id = a[0].track_id;
    } else {
      EXPECT_FALSE(a[0].new_track) << "frame " << i;
      EXPECT_EQ(a[0].track_id, id) << "frame " << i;
    }
  }
  EXPECT_EQ(tracker.live_tracks(), 1);
}

TEST(FaceTrackerTest, CrossingFacesKeepTheirTracks) {
  // Two faces of different pose moving towards each other, crossing at frame 5 (overlapping
  // boxes), and apart again: the constant-velocity prediction and the landmark shape keep them.
  FaceTracker tracker({}, Sequential);
  uint64_t left = 0, right = 0;
  for (int i = 0; i <= 10; ++i) {
    const float d = 30.0f * static_cast<float>(i);
    std::vector<AnalyzedFace> faces = {Face(50 + d, 100, 100, 0.0f), Face(350 - d, 110, 100, 0.4f)};
    auto a = tracker.Associate(kT0 + absl::Milliseconds(200 * i), faces);
    if (i == 0) {
      left = a[0].track_id;
      right = a[1].track_id;
      EXPECT_NE(left, right);
    } else {
      EXPECT_EQ(a[0].track_id, left) << "frame " << i;
      EXPECT_EQ(a[1].track_id, right) << "frame " << i;
    }
  }
}

TEST(FaceTrackerTest, LostTimeoutEndsATrack) {
  TrackerOptions options;
  options.lost_timeout = absl::Seconds(1);
  FaceTracker tracker(options, Sequential);
  const uint64_t first = tracker.Associate(kT0, {Face(10, 10)})[0].track_id;
  // Occluded for 0.8 s: the same track.
  tracker.Associate(kT0 + absl::Milliseconds(400), {});
  EXPECT_EQ(tracker.Associate(kT0 + absl::Milliseconds(800), {Face(12, 10)})[0].track_id, first);
  // Gone for 1.2 s: a new track.
  auto a = tracker.Associate(kT0 + absl::Milliseconds(2000), {Face(12, 10)});
  EXPECT_NE(a[0].track_id, first);
  EXPECT_TRUE(a[0].new_track);
  EXPECT_EQ(tracker.live_tracks(), 1);
}

TEST(FaceTrackerTest, FrameOutOfTimeOrderIsNotTracked) {
  FaceTracker tracker({}, Sequential);
  const uint64_t id = tracker.Associate(kT0 + absl::Seconds(1), {Face(10, 10)})[0].track_id;
  std::vector<AnalyzedFace> late = {Face(10, 10)};
  late[0].identity = Known("p_1");
  auto a = tracker.Associate(kT0, late);
  EXPECT_EQ(a[0].track_id, 0u);
  EXPECT_FALSE(a[0].skip_identity);
  auto d = tracker.Observe(a, late);
  EXPECT_EQ(d[0].track_id, 0u);
  ASSERT_TRUE(d[0].identity);
  EXPECT_EQ(d[0].identity->person_id, "p_1");
  EXPECT_EQ(*tracker.last_time(), kT0 + absl::Seconds(1));
  // The next in-order frame continues the track.
  EXPECT_EQ(tracker.Associate(kT0 + absl::Milliseconds(1200), {Face(11, 10)})[0].track_id, id);
}

TEST(FaceTrackerTest, EvidenceOutvotesABadFrameAndRelabelsTheTrackOnce) {
  FaceTracker tracker({}, Sequential);
  // Frame 0 misidentifies the child as p_2; then p_1 three times.
  const std::vector<IdentityResult> per_frame = {Known("p_2", 0.6f), Known("p_1"), Known("p_1"),
                                                 Known("p_1"), Known("p_1")};
  int relabels = 0;
  for (size_t i = 0; i < per_frame.size(); ++i) {
    std::vector<AnalyzedFace> faces = {Face(10.0f + i, 10)};
    auto a = tracker.Associate(kT0 + absl::Milliseconds(200 * i), faces);
    if (!a[0].skip_identity) faces[0].identity = per_frame[i];
    auto d = tracker.Observe(a, faces);
    ASSERT_TRUE(d[0].identity);
    if (i == 0) {
      EXPECT_EQ(d[0].identity->person_id, "p_2");
    }
    if (i >= 2) {
      EXPECT_EQ(d[0].identity->person_id, "p_1") << "frame " << i;
    }
    if (d[0].relabel_track) {
      ++relabels;
      EXPECT_EQ(d[0].identity->person_id, "p_1");
      EXPECT_TRUE(d[0].confident);
    }
  }
  EXPECT_EQ(relabels, 1);
}

TEST(FaceTrackerTest, ConfidentTrackSkipsTheFeatureAndRefreshes) {
  TrackerOptions options;
  options.refresh_every = 4;
  FaceTracker tracker(options, Sequential);
  std::vector<bool> skipped;
  for (int i = 0; i < 16; ++i) {
    std::vector<AnalyzedFace> faces = {Face(10.0f + 2 * i, 10)};
    auto a = tracker.Associate(kT0 + absl::Milliseconds(200 * i), faces);
    skipped.push_back(a[0].skip_identity);
    if (!a[0].skip_identity) faces[0].identity = Known("p_7");
    auto d = tracker.Observe(a, faces);
    ASSERT_TRUE(d[0].identity);
    EXPECT_EQ(d[0].identity->person_id, "p_7");
  }
  // Frames 0-2 build evidence (3 frames x 0.8 > margin 1.5 from frame 1 on, but 3 frames needed);
  // from then on three of every four frames skip.
  EXPECT_FALSE(skipped[0]);
  EXPECT_FALSE(skipped[1]);
  EXPECT_FALSE(skipped[2]);
  int computed = 0;
  for (size_t i = 3; i < skipped.size(); ++i) computed += skipped[i] ? 0 : 1;
  EXPECT_EQ(computed, 3);  // 13 frames, one feature every 4th
}

TEST(FaceTrackerTest, AJumpDoesNotSkip) {
  FaceTracker tracker({}, Sequential);
  for (int i = 0; i < 4; ++i) {
    std::vector<AnalyzedFace> faces = {Face(10, 10)};
    auto a = tracker.Associate(kT0 + absl::Milliseconds(200 * i), faces);
    if (!a[0].skip_identity) faces[0].identity = Known("p_1");
    tracker.Observe(a, faces);
  }
  // Matched with IoU < skip_min_iou: the same track, but the feature is computed.
  auto a = tracker.Associate(kT0 + absl::Milliseconds(800), {Face(45, 10)});
  EXPECT_FALSE(a[0].new_track);
  EXPECT_FALSE(a[0].skip_identity);
}

TEST(FaceTrackerTest, SixteenFacesGetSixteenTracks) {
  FaceTracker tracker;  // random ids
  for (int frame = 0; frame < 3; ++frame) {
    std::vector<AnalyzedFace> faces;
    for (int i = 0; i < 16; ++i) {
      faces.push_back(Face(130.0f * (i % 4) + frame, 130.0f * (i / 4), 100, 0.05f * (i % 3)));
      faces.back().identity = i % 2 ? Known("p_" + std::to_string(i)) : Unknown();
    }
    auto a = tracker.Associate(kT0 + absl::Milliseconds(200 * frame), faces);
    std::set<uint64_t> ids;
    for (const auto& x : a) ids.insert(x.track_id);
    EXPECT_EQ(ids.size(), 16u);
    EXPECT_FALSE(ids.contains(0));
    auto d = tracker.Observe(a, faces);
    for (int i = 0; i < 16; ++i) {
      ASSERT_TRUE(d[i].identity);
      EXPECT_EQ(d[i].identity->known, i % 2 == 1);
    }
  }
  EXPECT_EQ(tracker.live_tracks(), 16);
}

TEST(FaceTrackerTest, MaxTracksEndsTheLongestUnseen) {
  TrackerOptions options;
  options.max_tracks = 2;
  options.lost_timeout = absl::Seconds(10);
  FaceTracker tracker(options, Sequential);
  const uint64_t a = tracker.Associate(kT0, {Face(0, 0)})[0].track_id;
  const uint64_t b = tracker.Associate(kT0 + absl::Seconds(1), {Face(300, 0)})[0].track_id;
  tracker.Associate(kT0 + absl::Seconds(2), {Face(600, 0)});
  EXPECT_EQ(tracker.live_tracks(), 2);
  // `a` ended (longest unseen); `b` still lives.
  EXPECT_EQ(tracker.Associate(kT0 + absl::Seconds(3), {Face(300, 0)})[0].track_id, b);
  auto back = tracker.Associate(kT0 + absl::Seconds(4), {Face(0, 0)});
  EXPECT_NE(back[0].track_id, a);
  EXPECT_TRUE(back[0].new_track);
}

TEST(FaceTrackerTest, PinFixesTheLabel) {
  FaceTracker tracker({}, Sequential);
  std::vector<AnalyzedFace> faces = {Face(10, 10)};
  faces[0].identity = Unknown();
  auto a = tracker.Associate(kT0, faces);
  tracker.Observe(a, faces);
  EXPECT_TRUE(tracker.Pin(a[0].track_id, "p_3"));
  EXPECT_FALSE(tracker.Pin(12345, "p_3"));
  faces = {Face(11, 10)};
  a = tracker.Associate(kT0 + absl::Milliseconds(200), faces);
  EXPECT_TRUE(a[0].skip_identity);
  auto d = tracker.Observe(a, faces);
  ASSERT_TRUE(d[0].identity);
  EXPECT_EQ(d[0].identity->person_id, "p_3");
  EXPECT_TRUE(d[0].confident);
}

TEST(FaceTrackerTest, TrackIdsAreNonZeroAndDistinct) {
  std::set<uint64_t> ids;
  for (int i = 0; i < 1000; ++i) {
    const uint64_t id = NewTrackId();
    EXPECT_NE(id, 0u);
    EXPECT_LT(id, uint64_t{1} << 62);
    ids.insert(id);
  }
  EXPECT_EQ(ids.size(), 1000u);
}

}  // namespace
}  // namespace rubi::faces
