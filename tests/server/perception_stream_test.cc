// rubi.v1.Perception StreamFrames against an in-process rubid: analyses come
// back in order; WAIT analyses every frame; DROP_OLDEST under a sender that
// writes 20 frames before reading drops frames and counts every one of them
// in dropped_before; a bad frame is answered with `error` and the stream
// goes on. Concurrent streams and AnalyzeFrame calls share the store's
// group commit and each answer names its own, committed sightings.
#include <set>
#include <thread>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/server/face_test_util.h"

namespace rubi::testing {
namespace {

class StreamTest : public SharedFaceServerTest {
 protected:
  void SetUp() override {
    SharedFaceServerTest::SetUp();
    if (!Ready()) return;
    stub_ = v1::Perception::NewStub(Channel(server_->port()));
    photo_ = ReadFile(DemoDir() / "sample1.jpg");
  }

  v1::Frame PhotoFrame(uint64_t seq, v1::DropPolicy policy) {
    v1::Frame f = MakeFrame(Encoded(photo_), "stream-room", seq);
    f.set_drop_policy(policy);
    return f;
  }

  // Writes `n` frames (sequence 1..n) as fast as the transport takes them,
  // then half-closes; a separate thread reads every analysis.
  std::vector<v1::FrameAnalysis> Run(int n, v1::DropPolicy policy, bool read_concurrently,
                                     std::function<v1::Frame(int)> make = nullptr) {
    grpc::ClientContext ctx;
    SetDeadline(&ctx, 120);
    auto stream = stub_->StreamFrames(&ctx);
    std::vector<v1::FrameAnalysis> got;
    auto read_all = [&] {
      v1::FrameAnalysis a;
      while (stream->Read(&a)) got.push_back(a);
    };
    std::thread reader;
    if (read_concurrently) reader = std::thread(read_all);
    for (int i = 1; i <= n; ++i) {
      EXPECT_TRUE(stream->Write(make ? make(i) : PhotoFrame(i, policy)));
    }
    stream->WritesDone();
    if (read_concurrently) {
      reader.join();
    } else {
      read_all();
    }
    grpc::Status s = stream->Finish();
    EXPECT_TRUE(s.ok()) << s.error_message();
    return got;
  }

  std::unique_ptr<v1::Perception::Stub> stub_;
  std::string photo_;
};

TEST_F(StreamTest, WaitAnalysesEveryFrameInOrder) {
  std::vector<v1::FrameAnalysis> got = Run(8, v1::DROP_POLICY_WAIT, /*read_concurrently=*/true);
  ASSERT_EQ(got.size(), 8u);
  for (size_t i = 0; i < got.size(); ++i) {
    EXPECT_EQ(got[i].sequence(), i + 1);
    EXPECT_EQ(got[i].dropped_before(), 0u);
    EXPECT_FALSE(got[i].has_error()) << got[i].error().message();
    EXPECT_GE(got[i].faces_size(), 1);
  }
}

TEST_F(StreamTest, DropOldestCountsDropsUnderAFastSender) {
  const std::string before = server_->metrics().Scrape();
  // All 20 frames are written before a single analysis is read; the daemon
  // keeps reading (DROP_OLDEST) and analyses only the newest waiting frame.
  std::vector<v1::FrameAnalysis> got =
      Run(20, v1::DROP_POLICY_DROP_OLDEST, /*read_concurrently=*/false);
  ASSERT_GE(got.size(), 2u);
  EXPECT_LT(got.size(), 20u) << "a 20-frame burst against ~100 ms analyses must drop frames";
  EXPECT_EQ(got.front().sequence(), 1u);
  EXPECT_EQ(got.front().dropped_before(), 0u);
  EXPECT_EQ(got.back().sequence(), 20u) << "the newest frame is never dropped";
  uint32_t dropped = 0;
  for (size_t i = 0; i < got.size(); ++i) {
    if (i > 0) {
      EXPECT_GT(got[i].sequence(), got[i - 1].sequence());
      // Exactly the frames between two analysed ones were dropped.
      EXPECT_EQ(got[i].dropped_before(), got[i].sequence() - got[i - 1].sequence() - 1);
    }
    dropped += got[i].dropped_before();
  }
  EXPECT_EQ(got.size() + dropped, 20u);
  EXPECT_THAT(server_->metrics().Scrape(),
              ::testing::Not(::testing::HasSubstr("rubi_stream_frames_dropped_total 0\n")));
}

TEST_F(StreamTest, UnspecifiedPolicyIsDropOldest) {
  std::vector<v1::FrameAnalysis> got =
      Run(12, v1::DROP_POLICY_UNSPECIFIED, /*read_concurrently=*/false);
  uint32_t dropped = 0;
  for (const auto& a : got) dropped += a.dropped_before();
  EXPECT_GT(dropped, 0u);
  EXPECT_EQ(got.size() + dropped, 12u);
}

TEST_F(StreamTest, BadFrameIsAnsweredWithErrorAndTheStreamGoesOn) {
  std::vector<v1::FrameAnalysis> got =
      Run(3, v1::DROP_POLICY_WAIT, /*read_concurrently=*/true, [&](int i) {
        v1::Frame f = PhotoFrame(i, v1::DROP_POLICY_WAIT);
        if (i == 2) f.mutable_image()->set_encoded(photo_.substr(0, 1000));
        return f;
      });
  ASSERT_EQ(got.size(), 3u);
  EXPECT_FALSE(got[0].has_error());
  ASSERT_TRUE(got[1].has_error());
  EXPECT_EQ(got[1].sequence(), 2u);
  EXPECT_EQ(got[1].camera_id(), "cam0");
  EXPECT_EQ(got[1].error().code(), static_cast<int>(grpc::StatusCode::INVALID_ARGUMENT));
  EXPECT_THAT(got[1].error().message(), ::testing::HasSubstr("JPEG is truncated"));
  EXPECT_EQ(got[1].faces_size(), 0);
  EXPECT_FALSE(got[2].has_error());
  EXPECT_GE(got[2].faces_size(), 1);
}

TEST_F(StreamTest, EmptyStreamFinishesOk) {
  std::vector<v1::FrameAnalysis> got = Run(0, v1::DROP_POLICY_WAIT, true);
  EXPECT_TRUE(got.empty());
}

TEST_F(StreamTest, ClientCancelMidStreamLeavesTheDaemonServing) {
  {
    grpc::ClientContext ctx;
    SetDeadline(&ctx, 30);
    auto stream = stub_->StreamFrames(&ctx);
    for (int i = 1; i <= 5; ++i) stream->Write(PhotoFrame(i, v1::DROP_POLICY_DROP_OLDEST));
    ctx.TryCancel();
    stream->Finish().IgnoreError();
  }
  std::vector<v1::FrameAnalysis> got = Run(2, v1::DROP_POLICY_WAIT, true);
  EXPECT_EQ(got.size(), 2u);
}

TEST_F(StreamTest, ConcurrentStreamsAndCallsEachGetTheirOwnCommittedSightings) {
  constexpr int kStreams = 3, kFrames = 4, kUnary = 3;
  std::vector<std::vector<v1::FrameAnalysis>> streams(kStreams);
  std::vector<v1::FrameAnalysis> unary(kUnary);
  std::vector<std::thread> threads;
  for (int s = 0; s < kStreams; ++s) {
    threads.emplace_back([&, s] {
      streams[s] = Run(kFrames, v1::DROP_POLICY_WAIT, true, [&, s](int i) {
        v1::Frame f = PhotoFrame(i, v1::DROP_POLICY_WAIT);
        f.set_camera_id("cam-s" + std::to_string(s));
        return f;
      });
    });
  }
  threads.emplace_back([&] {
    for (int i = 0; i < kUnary; ++i) {
      v1::Frame f = PhotoFrame(i + 1, v1::DROP_POLICY_UNSPECIFIED);
      f.set_camera_id("cam-u");
      grpc::ClientContext ctx;
      SetDeadline(&ctx, 120);
      grpc::Status st = stub_->AnalyzeFrame(&ctx, f, &unary[i]);
      EXPECT_TRUE(st.ok()) << st.error_message();
    }
  });
  for (auto& t : threads) t.join();
  std::set<std::string> ids;
  auto check = [&](const v1::FrameAnalysis& a, const std::string& camera) {
    EXPECT_FALSE(a.has_error()) << a.error().message();
    EXPECT_EQ(a.camera_id(), camera);
    ASSERT_GE(a.faces_size(), 1);
    for (const auto& face : a.faces()) {
      EXPECT_TRUE(ids.insert(face.sighting_id()).second) << face.sighting_id();
      auto id = server::ParseSightingId(face.sighting_id(), "sighting_id");
      ASSERT_TRUE(id.ok()) << id.status();
      // Answered only after the commit: the sighting is in the store.
      auto stored = server_->data_store().GetSighting(*id);
      ASSERT_TRUE(stored.ok()) << stored.status();
      EXPECT_EQ(stored->camera, camera);
      EXPECT_EQ(stored->classroom, "stream-room");
    }
  };
  for (int s = 0; s < kStreams; ++s) {
    ASSERT_EQ(streams[s].size(), size_t{kFrames});
    for (const auto& a : streams[s]) check(a, "cam-s" + std::to_string(s));
  }
  for (const auto& a : unary) check(a, "cam-u");
}

}  // namespace
}  // namespace rubi::testing
