// Fuzzing the Classroom, Analytics, People and Perception request validators
// through gRPC against an in-process rubid on 127.0.0.1:0 (":memory:" store
// seeded with two people, activities and sightings). Requests carry
// classroom / activity / person / sighting ids drawn from valid values, near
// misses and hostile strings; timestamps at the int64 and nanos extremes;
// thresholds and bin widths that are NaN, infinite, denormal, negative or
// huge; enums outside their range; judge rankings of every shape; frames
// with mutated images and capture times. Face calls run on the real pipeline
// when the face-api weights are installed, else they must answer
// FAILED_PRECONDITION.
// Property: OK or one of INVALID_ARGUMENT, NOT_FOUND, FAILED_PRECONDITION,
// ALREADY_EXISTS, RESOURCE_EXHAUSTED, OUT_OF_RANGE with a message - never
// INTERNAL or UNKNOWN - and the daemon still answers afterwards.
// Strings are kept valid UTF-8: proto3 refuses invalid UTF-8 while parsing,
// inside gRPC, before rubid sees the request (see docs/testing.md).
// Iterations share the store: replay with RUBI_FUZZ_SEED + RUBI_FUZZ_ITERS.
#include <filesystem>
#include <limits>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "gtest/gtest.h"
#include "rubi/v1/analytics.grpc.pb.h"
#include "rubi/v1/classroom.grpc.pb.h"
#include "rubi/v1/people.grpc.pb.h"
#include "rubi/v1/perception.grpc.pb.h"
#include "server/model_registry.h"
#include "server/rubid_server.h"
#include "server/status.h"
#include "spdlog/spdlog.h"
#include "tests/fuzz/fuzz_util.h"
#include "tests/unit/test_models.h"

namespace rubi::fuzz {
namespace {

namespace fs = std::filesystem;
using absl::StatusCode;

constexpr int64_t kT0 = 1700000000;
const std::vector<std::string> kRooms = {"room-1", "room-2"};

fs::path FaceApiDir() { return fs::path(RUBI_SOURCE_DIR) / "var/models/face-api"; }
bool HaveFaceModels() {
  return fs::exists(FaceApiDir() / "face_landmark_68_model-weights_manifest.json");
}

// Printable ASCII only (see the header comment on UTF-8).
std::string Utf8Safe(std::string s) {
  for (char& c : s) {
    if (static_cast<unsigned char>(c) >= 0x80) c = '?';
  }
  return s;
}

class ServicesFuzz : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    spdlog::set_level(spdlog::level::warn);
    server::Config c;
    c.listen = "127.0.0.1:0";
    c.metrics_listen = "";
    c.log_level = "off";
    c.store_path = ":memory:";
    c.faces_enabled = HaveFaceModels() ? "true" : "false";
    c.faceapi_dir = FaceApiDir().string();
    c.face_workers = 2;
    c.max_pixels = 1 << 20;
    c.shutdown_grace_seconds = 1;
    aor::testing::TestModelSpec spec;
    auto models = server::ModelRegistry::FromModels(
        {std::make_shared<const aor::ObjectModel>(aor::testing::MakeTestModel(spec))});
    ASSERT_TRUE(models.ok()) << models.status();
    auto s = server::RubidServer::Start(c, *std::move(models));
    ASSERT_TRUE(s.ok()) << s.status();
    server_ = s->release();
    Seed();
  }
  static void TearDownTestSuite() {
    delete server_;
    server_ = nullptr;
  }

  // Two people per room, two ended activities and one open, sightings in them.
  static void Seed() {
    server::Store& store = server_->data_store();
    for (const std::string& room : kRooms) {
      for (const char* name : {"Ann", "Bob"}) {
        auto p = store.AddPerson(room, name, "toddler", "deep", {}, absl::Now());
        ASSERT_TRUE(p.ok()) << p.status();
        people_->push_back(server::PersonIdString(p->id));
      }
    }
    auto classroom = v1::Classroom::NewStub(Channel());
    for (int a = 0; a < 3; ++a) {
      grpc::ClientContext ctx;
      v1::StartActivityRequest req;
      req.set_classroom_id(kRooms[0]);
      req.set_robot_id("rubi-1");
      req.set_name(a == 1 ? "song" : "game");
      req.set_kind(a == 1 ? v1::ACTIVITY_KIND_SONG : v1::ACTIVITY_KIND_GAME);
      req.mutable_start_time()->set_seconds(kT0 + 100 * a);
      v1::StartActivityResponse resp;
      grpc::Status st = classroom->StartActivity(&ctx, req, &resp);
      ASSERT_TRUE(st.ok()) << st.error_message();
      activities_->push_back(resp.activity_id());
      std::vector<server::SightingRecord> rows;
      for (int k = 0; k < 4; ++k) {
        server::SightingRecord r;
        r.person_id = k % 2 == 0 ? std::optional<int64_t>(1 + k / 2) : std::nullopt;
        r.classroom = kRooms[0];
        r.robot = "rubi-1";
        r.camera = "cam0";
        r.capture_time = absl::FromUnixSeconds(kT0 + 100 * a + 10 + k);
        r.expressions = {0.01f, 0.01f, 0.01f, k == 0 ? 0.99f : 0.5f, 0.01f, 0.01f, 0.2f};
        r.pipeline = "deep";
        rows.push_back(r);
      }
      auto ids = store.AddSightings(rows);
      ASSERT_TRUE(ids.ok()) << ids.status();
      for (int64_t id : *ids) sightings_->push_back(server::SightingIdString(id));
      if (a < 2) {
        grpc::ClientContext ectx;
        v1::EndActivityRequest end;
        end.set_activity_id(resp.activity_id());
        end.mutable_end_time()->set_seconds(kT0 + 100 * a + 60);
        v1::EndActivityResponse eresp;
        st = classroom->EndActivity(&ectx, end, &eresp);
        ASSERT_TRUE(st.ok()) << st.error_message();
      }
    }
  }

  static std::shared_ptr<grpc::Channel> Channel() {
    grpc::ChannelArguments args;
    args.SetMaxSendMessageSize(64 << 20);
    args.SetMaxReceiveMessageSize(64 << 20);
    return grpc::CreateCustomChannel("127.0.0.1:" + std::to_string(server_->port()),
                                     grpc::InsecureChannelCredentials(), args);
  }

  void SetUp() override {
    ASSERT_NE(server_, nullptr);
    auto ch = Channel();
    classroom_ = v1::Classroom::NewStub(ch);
    analytics_ = v1::Analytics::NewStub(ch);
    people_stub_ = v1::People::NewStub(ch);
    perception_ = v1::Perception::NewStub(ch);
  }

  std::string Room(std::mt19937_64& rng) {
    return Utf8Safe(Coin(rng, 0.7) ? Pick(rng, kRooms) : InterestingString(rng, kRooms));
  }
  std::string Id(std::mt19937_64& rng, const std::vector<std::string>& valid) {
    return Utf8Safe(Coin(rng, 0.5) && !valid.empty() ? Pick(rng, valid)
                                                     : InterestingString(rng, valid));
  }

  void RandomTime(std::mt19937_64& rng, google::protobuf::Timestamp* ts) {
    if (Coin(rng, 0.6)) {
      ts->set_seconds(kT0 + static_cast<int64_t>(Below(rng, 400)) - 50);
    } else {
      ts->set_seconds(InterestingInt(rng));
    }
    if (Coin(rng, 0.3)) ts->set_nanos(static_cast<int32_t>(InterestingInt(rng)));
  }
  void RandomRange(std::mt19937_64& rng, v1::TimeRange* r) {
    if (Coin(rng, 0.7)) RandomTime(rng, r->mutable_start_time());
    if (Coin(rng, 0.7)) RandomTime(rng, r->mutable_end_time());
  }
  double Threshold(std::mt19937_64& rng) {
    return Coin(rng, 0.5) ? std::uniform_real_distribution<double>(0, 1)(rng)
                          : InterestingDouble(rng);
  }
  int Enum(std::mt19937_64& rng, int n) {
    return Coin(rng, 0.85) ? static_cast<int>(Below(rng, n))
                           : static_cast<int>(InterestingInt(rng));
  }

  v1::Frame RandomFrame(std::mt19937_64& rng) {
    static const std::vector<std::string> images = [] {
      std::vector<std::string> out;
      for (const char* ext : {".jpg", ".png"}) {
        cv::Mat m(24, 32, CV_8UC3, cv::Scalar(90, 140, 200));
        cv::circle(m, {16, 12}, 8, cv::Scalar(30, 60, 90), -1);
        std::vector<uchar> buf;
        cv::imencode(ext, m, buf);
        out.emplace_back(buf.begin(), buf.end());
      }
      return out;
    }();
    v1::Frame f;
    f.set_classroom_id(Room(rng));
    f.set_robot_id(Coin(rng, 0.8) ? "rubi-1" : Utf8Safe(InterestingString(rng, {"rubi-1"})));
    f.set_camera_id(Coin(rng, 0.8) ? "cam0" : Utf8Safe(InterestingString(rng, {"cam0"})));
    f.set_sequence(static_cast<uint64_t>(InterestingInt(rng)));
    if (Coin(rng, 0.8)) {
      f.mutable_capture_time()->set_seconds(absl::ToUnixSeconds(absl::Now()));
      if (Coin(rng, 0.3)) RandomTime(rng, f.mutable_capture_time());
    }
    if (Coin(rng, 0.8)) {
      f.mutable_image()->set_encoded(Coin(rng, 0.3) ? Pick(rng, images)
                                                    : MutateBytes(rng, Pick(rng, images), images));
    } else if (Coin(rng)) {
      v1::RawImage* raw = f.mutable_image()->mutable_raw();
      raw->set_width(static_cast<uint32_t>(Below(rng, 40)));
      raw->set_height(static_cast<uint32_t>(Below(rng, 40)));
      raw->set_format(static_cast<v1::PixelFormat>(Enum(rng, 7)));
      raw->set_pixels(std::string(Below(rng, 4000), '\x7f'));
    }
    f.set_drop_policy(static_cast<v1::DropPolicy>(Enum(rng, 3)));
    return f;
  }

  // One random call; returns its status.
  grpc::Status Call(std::mt19937_64& rng, std::string* what) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
    switch (Below(rng, 12)) {
      case 0: {
        v1::GetRubiGramRequest r;
        r.set_classroom_id(Room(rng));
        if (Coin(rng, 0.8)) RandomRange(rng, r.mutable_range());
        r.set_weighting(static_cast<v1::RubiGramWeighting>(Enum(rng, 3)));
        r.set_min_support(static_cast<uint32_t>(Coin(rng) ? Below(rng, 4) : InterestingInt(rng)));
        *what = r.ShortDebugString();
        v1::RubiGram resp;
        return analytics_->GetRubiGram(&ctx, r, &resp);
      }
      case 1: {
        v1::GetActivityPreferencesRequest r;
        r.set_classroom_id(Room(rng));
        if (Coin(rng, 0.8)) RandomRange(rng, r.mutable_range());
        r.set_channel(static_cast<v1::ExpressionChannel>(Enum(rng, 8)));
        r.set_threshold(Threshold(rng));
        *what = r.ShortDebugString();
        v1::ActivityPreferences resp;
        return analytics_->GetActivityPreferences(&ctx, r, &resp);
      }
      case 2: {
        v1::CompareWithRatingsRequest r;
        r.set_classroom_id(Room(rng));
        if (Coin(rng, 0.8)) RandomRange(rng, r.mutable_range());
        r.set_threshold(Threshold(rng));
        r.set_score(static_cast<v1::PreferenceScore>(Enum(rng, 4)));
        const size_t judges = Below(rng, 5);
        for (size_t j = 0; j < judges; ++j) {
          v1::JudgeRanking* jr = r.add_judges();
          jr->set_judge(Coin(rng, 0.9) ? "judge" + std::to_string(j) : "");
          for (const char* act : {"game", "song", "story"}) {
            if (Coin(rng, 0.85)) {
              (*jr->mutable_ranks())[act] =
                  Coin(rng, 0.7) ? static_cast<double>(1 + Below(rng, 3)) : InterestingDouble(rng);
            }
          }
          if (Coin(rng, 0.1)) (*jr->mutable_ranks())[Utf8Safe(InterestingString(rng, {}))] = 1;
        }
        *what = r.ShortDebugString();
        v1::RatingsComparison resp;
        return analytics_->CompareWithRatings(&ctx, r, &resp);
      }
      case 3: {
        v1::GetExpressionTimelineRequest r;
        r.set_classroom_id(Room(rng));
        if (Coin(rng, 0.8)) RandomRange(rng, r.mutable_range());
        r.set_activity_name(Coin(rng, 0.7) ? Pick(rng, std::vector<std::string>{"game", "song"})
                                           : Utf8Safe(InterestingString(rng, {"song"})));
        r.set_channel(static_cast<v1::ExpressionChannel>(Enum(rng, 8)));
        r.set_bin_width_seconds(Coin(rng, 0.5) ? 1.0 + Below(rng, 30) : InterestingDouble(rng));
        *what = r.ShortDebugString();
        v1::ExpressionTimeline resp;
        return analytics_->GetExpressionTimeline(&ctx, r, &resp);
      }
      case 4: {
        v1::StartActivityRequest r;
        r.set_classroom_id(Room(rng));
        r.set_robot_id(Coin(rng, 0.7) ? "rubi-" + std::to_string(Below(rng, 3))
                                      : Utf8Safe(InterestingString(rng, {"rubi-1"})));
        r.set_name(Coin(rng, 0.7) ? "game" : Utf8Safe(InterestingString(rng, {"song"})));
        r.set_kind(static_cast<v1::ActivityKind>(Enum(rng, 5)));
        if (Coin(rng, 0.9)) RandomTime(rng, r.mutable_start_time());
        *what = r.ShortDebugString();
        v1::StartActivityResponse resp;
        grpc::Status s = classroom_->StartActivity(&ctx, r, &resp);
        if (s.ok()) activities_->push_back(resp.activity_id());
        return s;
      }
      case 5: {
        v1::EndActivityRequest r;
        r.set_activity_id(Id(rng, *activities_));
        if (Coin(rng, 0.9)) RandomTime(rng, r.mutable_end_time());
        *what = r.ShortDebugString();
        v1::EndActivityResponse resp;
        return classroom_->EndActivity(&ctx, r, &resp);
      }
      case 6: {
        v1::ListActivitiesRequest r;
        r.set_classroom_id(Room(rng));
        if (Coin(rng, 0.6)) RandomRange(rng, r.mutable_range());
        if (Coin(rng, 0.3)) r.set_name(Utf8Safe(InterestingString(rng, {"game"})));
        *what = r.ShortDebugString();
        v1::ListActivitiesResponse resp;
        return classroom_->ListActivities(&ctx, r, &resp);
      }
      case 7: {
        v1::ListPeopleRequest r;
        if (Coin(rng, 0.8)) r.set_classroom_id(Room(rng));
        *what = r.ShortDebugString();
        v1::ListPeopleResponse resp;
        return people_stub_->ListPeople(&ctx, r, &resp);
      }
      case 8: {
        v1::RelabelRequest r;
        r.set_sighting_id(Id(rng, *sightings_));
        if (Coin(rng, 0.8)) r.set_person_id(Id(rng, *people_));
        *what = r.ShortDebugString();
        v1::RelabelResponse resp;
        return people_stub_->Relabel(&ctx, r, &resp);
      }
      case 9: {
        // Deletes only ids that are not the seeded people (they must survive
        // for the other calls to reach deep code), or near misses of them.
        v1::DeletePersonRequest r;
        std::string id = Utf8Safe(InterestingString(rng, *people_));
        if (std::find(people_->begin(), people_->end(), id) != people_->end()) id += "9";
        r.set_person_id(id);
        *what = r.ShortDebugString();
        v1::DeletePersonResponse resp;
        return people_stub_->DeletePerson(&ctx, r, &resp);
      }
      case 10: {
        v1::EnrollPersonRequest r;
        r.set_classroom_id(Room(rng));
        r.set_name(Utf8Safe(InterestingString(rng, {"Cy"})));
        r.set_role(static_cast<v1::Role>(Enum(rng, 4)));
        const size_t n = Below(rng, 3);
        for (size_t i = 0; i < n; ++i) *r.add_images()->mutable_image() = RandomFrame(rng).image();
        *what = r.ShortDebugString().substr(0, 300);
        v1::Person resp;
        return people_stub_->EnrollPerson(&ctx, r, &resp);
      }
      default: {
        v1::Frame f = RandomFrame(rng);
        *what = f.ShortDebugString().substr(0, 300);
        v1::FrameAnalysis resp;
        return perception_->AnalyzeFrame(&ctx, f, &resp);
      }
    }
  }

  static inline server::RubidServer* server_ = nullptr;
  static inline std::vector<std::string>* people_ = new std::vector<std::string>;
  static inline std::vector<std::string>* activities_ = new std::vector<std::string>;
  static inline std::vector<std::string>* sightings_ = new std::vector<std::string>;
  std::unique_ptr<v1::Classroom::Stub> classroom_;
  std::unique_ptr<v1::Analytics::Stub> analytics_;
  std::unique_ptr<v1::People::Stub> people_stub_;
  std::unique_ptr<v1::Perception::Stub> perception_;
};

TEST_F(ServicesFuzz, RandomRequests) {
  const auto allowed = {StatusCode::kInvalidArgument,    StatusCode::kNotFound,
                        StatusCode::kFailedPrecondition, StatusCode::kAlreadyExists,
                        StatusCode::kResourceExhausted,  StatusCode::kOutOfRange};
  int ok = 0;
  // A connection the transport closed under the call (seen once in CI on a
  // loaded machine) is not an answer from rubid: reconnect and go on, but
  // only a few times per run - a daemon that drops connections fails.
  int transport_drops = 0;
  ForEachIteration(Params(3000), [&](int, std::mt19937_64& rng) {
    std::string what;
    grpc::Status s = Call(rng, &what);
    if (s.error_code() == grpc::StatusCode::UNAVAILABLE && transport_drops < 2) {
      std::printf("transport dropped (%s) on: %s\n", s.error_message().c_str(),
                  what.substr(0, 120).c_str());
      ++transport_drops;
      SetUp();
      return;
    }
    ASSERT_TRUE(StatusAllowed(server::FromGrpcStatus(s), allowed)) << what;
    ok += s.ok();
  });
  // The daemon still answers a plain query after all of that.
  grpc::ClientContext ctx;
  v1::ListActivitiesRequest r;
  r.set_classroom_id(kRooms[0]);
  v1::ListActivitiesResponse resp;
  grpc::Status s = classroom_->ListActivities(&ctx, r, &resp);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_GE(resp.activities_size(), 3);
  std::printf("%d calls answered OK\n", ok);
}

}  // namespace
}  // namespace rubi::fuzz
