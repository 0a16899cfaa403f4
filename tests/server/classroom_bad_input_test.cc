// Issue 4 item 8 through gRPC against a real rubid child process: unknown
// classroom / activity ids, EndActivity twice, overlapping activities on one
// robot, reversed time ranges, ratings of the wrong length and with ties.
// Each error has its exact status code and a message substring, and a failed
// call leaves ListActivities as it was. The classroom is made known by
// enrolling people straight into the store file before rubid opens it (no
// face models needed), and the sightings the ratings need are written the
// same way while rubid runs (WAL lets both processes use the file).
#include <memory>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "rubi/v1/analytics.grpc.pb.h"
#include "rubi/v1/classroom.grpc.pb.h"
#include "server/store/sqlite_store.h"
#include "tests/server/rubid_test_util.h"

namespace rubi {
namespace {

using ::testing::HasSubstr;
namespace fs = std::filesystem;

constexpr int64_t kT0 = 1700000000;  // 2023-11-14T22:13:20Z, well in the past
constexpr char kRoom[] = "room-1";

google::protobuf::Timestamp At(int64_t offset_seconds) {
  google::protobuf::Timestamp ts;
  ts.set_seconds(kT0 + offset_seconds);
  return ts;
}

class ClassroomBadInputTest : public ::testing::Test {
 protected:
  void SetUp() override {
    store_path_ = (rubid_.dir() / "rubi.db").string();
    {
      auto store = server::SqliteStore::OpenFile(store_path_);
      ASSERT_TRUE(store.ok()) << store.status();
      for (const char* name : {"Ann", "Bob"}) {
        auto p = (*store)->AddPerson(kRoom, name, "toddler", "deep", {}, absl::Now());
        ASSERT_TRUE(p.ok()) << p.status();
        person_ids_.push_back(p->id);
      }
    }
    rubid_.Start({"--model-dir", testing::WriteTestModel(rubid_.dir()).string(), "--store",
                  store_path_, "--faces", "false", "--log-level", "warn"});
    ASSERT_GT(rubid_.port(), 0);
    auto channel = grpc::CreateChannel("127.0.0.1:" + std::to_string(rubid_.port()),
                                       grpc::InsecureChannelCredentials());
    classroom_ = v1::Classroom::NewStub(channel);
    analytics_ = v1::Analytics::NewStub(channel);
  }

  grpc::Status Start(const std::string& room, const std::string& robot, const std::string& name,
                     int64_t offset, std::string* id) {
    v1::StartActivityRequest req;
    req.set_classroom_id(room);
    req.set_robot_id(robot);
    req.set_name(name);
    req.set_kind(v1::ACTIVITY_KIND_SONG);
    *req.mutable_start_time() = At(offset);
    v1::StartActivityResponse resp;
    grpc::ClientContext ctx;
    testing::SetDeadline(&ctx);
    grpc::Status s = classroom_->StartActivity(&ctx, req, &resp);
    if (id) *id = resp.activity_id();
    return s;
  }

  grpc::Status End(const std::string& id, int64_t offset, v1::EndActivityResponse* resp = nullptr) {
    v1::EndActivityRequest req;
    req.set_activity_id(id);
    *req.mutable_end_time() = At(offset);
    v1::EndActivityResponse local;
    grpc::ClientContext ctx;
    testing::SetDeadline(&ctx);
    return classroom_->EndActivity(&ctx, req, resp ? resp : &local);
  }

  std::vector<v1::Activity> List() {
    v1::ListActivitiesRequest req;
    req.set_classroom_id(kRoom);
    v1::ListActivitiesResponse resp;
    grpc::ClientContext ctx;
    testing::SetDeadline(&ctx);
    grpc::Status s = classroom_->ListActivities(&ctx, req, &resp);
    EXPECT_TRUE(s.ok()) << s.error_message();
    return {resp.activities().begin(), resp.activities().end()};
  }

  // Three ended songs of robot r1 with sightings whose joy counts (> 0.95)
  // are Bus Song 1, Blocks 2, Bubbles 3.
  void MakeRatedActivities() {
    const std::vector<std::pair<std::string, int64_t>> acts = {
        {"Bus Song", 0}, {"Blocks", 100}, {"Bubbles", 200}};
    std::vector<std::string> ids;
    for (const auto& [name, offset] : acts) {
      std::string id;
      ASSERT_TRUE(Start(kRoom, "r1", name, offset, &id).ok());
      ASSERT_TRUE(End(id, offset + 60).ok());
      ids.push_back(id);
    }
    auto store = server::SqliteStore::OpenFile(store_path_);
    ASSERT_TRUE(store.ok()) << store.status();
    std::vector<server::SightingRecord> rows;
    for (size_t a = 0; a < ids.size(); ++a) {
      for (int k = 0; k < 4; ++k) {
        server::SightingRecord r;
        r.person_id = person_ids_[k % 2];
        r.classroom = kRoom;
        r.robot = "r1";
        r.camera = "cam";
        r.activity_id = ids[a];
        r.capture_time = absl::FromUnixSeconds(kT0 + acts[a].second + 10 + k);
        r.expressions[3] = k <= static_cast<int>(a) ? 0.99f : 0.2f;  // joy
        rows.push_back(r);
      }
    }
    auto added = (*store)->AddSightings(rows);
    ASSERT_TRUE(added.ok()) << added.status();
  }

  grpc::Status Compare(const std::vector<std::map<std::string, double>>& judges,
                       v1::RatingsComparison* out) {
    v1::CompareWithRatingsRequest req;
    req.set_classroom_id(kRoom);
    for (size_t j = 0; j < judges.size(); ++j) {
      auto* judge = req.add_judges();
      judge->set_judge("judge" + std::to_string(j + 1));
      for (const auto& [name, rank] : judges[j]) (*judge->mutable_ranks())[name] = rank;
    }
    grpc::ClientContext ctx;
    testing::SetDeadline(&ctx);
    return analytics_->CompareWithRatings(&ctx, req, out);
  }

  testing::RubidProcess rubid_;
  std::string store_path_;
  std::vector<int64_t> person_ids_;
  std::unique_ptr<v1::Classroom::Stub> classroom_;
  std::unique_ptr<v1::Analytics::Stub> analytics_;
};

TEST_F(ClassroomBadInputTest, UnknownClassroomAndActivityIds) {
  grpc::Status s = Start("no-such-room", "r1", "Bus Song", 0, nullptr);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_THAT(s.error_message(), HasSubstr("classroom 'no-such-room' is unknown"));

  s = End("a_999", 10);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_THAT(s.error_message(), HasSubstr("activity 'a_999' not found"));
  s = End("bus-song", 10);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(),
              HasSubstr("activity_id \"bus-song\" is not an activity id (a_<number>)"));

  v1::GetRubiGramRequest rg;
  rg.set_classroom_id("no-such-room");
  v1::RubiGram gram;
  grpc::ClientContext ctx;
  testing::SetDeadline(&ctx);
  s = analytics_->GetRubiGram(&ctx, rg, &gram);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_THAT(s.error_message(), HasSubstr("no-such-room"));
  EXPECT_TRUE(List().empty());
}

TEST_F(ClassroomBadInputTest, EndTwiceAndEndBeforeStart) {
  std::string id;
  ASSERT_TRUE(Start(kRoom, "r1", "Bus Song", 0, &id).ok());
  grpc::Status s = End(id, -5);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("is before the start of activity " + id));
  ASSERT_EQ(List().size(), 1u);
  EXPECT_FALSE(List()[0].has_end_time()) << "a rejected end must not close the activity";

  v1::EndActivityResponse ended;
  ASSERT_TRUE(End(id, 60, &ended).ok());
  EXPECT_EQ(ended.activity().end_time().seconds(), kT0 + 60);
  s = End(id, 90);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(s.error_message(), HasSubstr("activity " + id + " already ended at"));
  ASSERT_EQ(List().size(), 1u);
  EXPECT_EQ(List()[0].end_time().seconds(), kT0 + 60) << "the first end time stays";
}

TEST_F(ClassroomBadInputTest, OverlappingActivitiesOnOneRobot) {
  std::string first;
  ASSERT_TRUE(Start(kRoom, "r1", "Bus Song", 100, &first).ok());
  grpc::Status s = Start(kRoom, "r1", "Blocks", 130, nullptr);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(s.error_message(), HasSubstr("robot 'r1' already runs activity " + first));
  EXPECT_EQ(List().size(), 1u);

  ASSERT_TRUE(End(first, 160).ok());
  s = Start(kRoom, "r1", "Blocks", 159, nullptr);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(s.error_message(), HasSubstr("falls inside activity " + first));
  s = Start(kRoom, "r1", "Blocks", 50, nullptr);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(s.error_message(), HasSubstr("activities of one robot cannot overlap"));
  EXPECT_EQ(List().size(), 1u);

  // Another robot may run at the same time; r1 may go on once ended.
  EXPECT_TRUE(Start(kRoom, "r2", "Blocks", 130, nullptr).ok());
  EXPECT_TRUE(Start(kRoom, "r1", "Blocks", 160, nullptr).ok());
  EXPECT_EQ(List().size(), 3u);
}

TEST_F(ClassroomBadInputTest, ReversedTimeRanges) {
  v1::TimeRange reversed;
  *reversed.mutable_start_time() = At(100);
  *reversed.mutable_end_time() = At(50);
  // Every query that takes a range refuses a reversed one the same way.
  auto expect_refused = [&](auto req, auto resp, auto call) {
    req.set_classroom_id(kRoom);
    *req.mutable_range() = reversed;
    grpc::ClientContext ctx;
    testing::SetDeadline(&ctx);
    grpc::Status s = call(&ctx, req, &resp);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_THAT(s.error_message(), HasSubstr("time range is reversed"));
  };
  expect_refused(v1::ListActivitiesRequest(), v1::ListActivitiesResponse(),
                 [&](auto* ctx, const auto& req, auto* resp) {
                   return classroom_->ListActivities(ctx, req, resp);
                 });
  expect_refused(v1::GetRubiGramRequest(), v1::RubiGram(),
                 [&](auto* ctx, const auto& req, auto* resp) {
                   return analytics_->GetRubiGram(ctx, req, resp);
                 });
  expect_refused(v1::GetActivityPreferencesRequest(), v1::ActivityPreferences(),
                 [&](auto* ctx, const auto& req, auto* resp) {
                   return analytics_->GetActivityPreferences(ctx, req, resp);
                 });
}

TEST_F(ClassroomBadInputTest, RatingsWrongLengthAndTies) {
  ASSERT_NO_FATAL_FAILURE(MakeRatedActivities());
  v1::RatingsComparison out;
  grpc::Status s = Compare(
      {{{"Bus Song", 1}, {"Blocks", 2}, {"Bubbles", 3}}, {{"Bus Song", 1}, {"Blocks", 2}}}, &out);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("ranks 2 activities"));
  EXPECT_THAT(s.error_message(), HasSubstr("every judge must rank the same activities"));

  s = Compare({{{"Bus Song", 1}, {"Blocks", 2}}}, &out);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("at least 3"));

  s = Compare({{{"Bus Song", 1}, {"Blocks", 2}, {"Painting", 3}}}, &out);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_THAT(s.error_message(), HasSubstr("'Painting' is ranked but has no ended trial"));

  // Ties are average ranks: {1, 1, 3} is {1.5, 1.5, 3}. In name order
  // (Blocks, Bubbles, Bus Song) ranks (1.5, 3, 1.5) against raw joy counts
  // (2, 3, 1): r = 1.5 / sqrt(1.5 * 2) = 0.8660.
  v1::RatingsComparison tied, averaged;
  ASSERT_TRUE(Compare({{{"Bus Song", 1}, {"Blocks", 1}, {"Bubbles", 3}}}, &tied).ok());
  ASSERT_TRUE(Compare({{{"Bus Song", 1.5}, {"Blocks", 1.5}, {"Bubbles", 3}}}, &averaged).ok());
  ASSERT_EQ(tied.activities_size(), 3);
  EXPECT_EQ(tied.activities(0), "Blocks");
  EXPECT_DOUBLE_EQ(tied.mean_ranks(0), 1.5);
  EXPECT_DOUBLE_EQ(tied.mean_ranks(2), 1.5);
  const v1::ChannelAgreement* joy = nullptr;
  for (const auto& c : tied.channels()) {
    if (c.channel() == v1::EXPRESSION_CHANNEL_JOY) joy = &c;
  }
  ASSERT_NE(joy, nullptr);
  EXPECT_TRUE(joy->vs_mean().defined());
  EXPECT_NEAR(joy->vs_mean().r(), 1.5 / std::sqrt(3.0), 1e-9);
  EXPECT_EQ(joy->vs_mean().degrees_of_freedom(), 1u);
  ASSERT_EQ(joy->scores_size(), 3);
  EXPECT_DOUBLE_EQ(joy->scores(0), 2.0);
  EXPECT_DOUBLE_EQ(joy->scores(1), 3.0);
  EXPECT_DOUBLE_EQ(joy->scores(2), 1.0);
  for (int c = 0; c < tied.channels_size(); ++c) {
    EXPECT_DOUBLE_EQ(tied.channels(c).vs_mean().r(), averaged.channels(c).vs_mean().r());
  }
}

// Every Classroom and Analytics method is counted in /metrics, by status code.
TEST_F(ClassroomBadInputTest, EveryClassroomAndAnalyticsMethodHasRequestMetrics) {
  std::string id;
  ASSERT_TRUE(Start(kRoom, "rubi-1", "Bus Song", 0, &id).ok());
  EXPECT_EQ(End("bus-song", 10).error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  auto call = [&](auto method, auto request, auto* response) {
    grpc::ClientContext ctx;
    testing::SetDeadline(&ctx);
    request.set_classroom_id(kRoom);
    return method(&ctx, request, response);
  };
  v1::ListActivitiesResponse listed;
  EXPECT_TRUE(call([&](auto* c, auto& r, auto* o) { return classroom_->ListActivities(c, r, o); },
                   v1::ListActivitiesRequest(), &listed)
                  .ok());
  v1::RubiGram gram;
  EXPECT_TRUE(call([&](auto* c, auto& r, auto* o) { return analytics_->GetRubiGram(c, r, o); },
                   v1::GetRubiGramRequest(), &gram)
                  .ok());
  v1::ActivityPreferences prefs;
  EXPECT_TRUE(
      call([&](auto* c, auto& r, auto* o) { return analytics_->GetActivityPreferences(c, r, o); },
           v1::GetActivityPreferencesRequest(), &prefs)
          .ok());
  v1::RatingsComparison cmp;
  call([&](auto* c, auto& r, auto* o) { return analytics_->CompareWithRatings(c, r, o); },
       v1::CompareWithRatingsRequest(), &cmp);
  v1::ExpressionTimeline timeline;
  EXPECT_EQ(
      call([&](auto* c, auto& r, auto* o) { return analytics_->GetExpressionTimeline(c, r, o); },
           v1::GetExpressionTimelineRequest(), &timeline)
          .error_code(),
      grpc::StatusCode::INVALID_ARGUMENT);  // no activity_name
  const std::string metrics = testing::HttpGet(rubid_.metrics_port(), "/metrics");
  for (const char* method :
       {"StartActivity", "EndActivity", "ListActivities", "GetRubiGram", "GetActivityPreferences",
        "CompareWithRatings", "GetExpressionTimeline"}) {
    EXPECT_THAT(metrics, HasSubstr(absl::StrCat("rubi_rpc_duration_seconds_count{method=\"", method,
                                                "\"} 1")))
        << method;
  }
  EXPECT_THAT(metrics, HasSubstr("rubi_rpc_requests_total{code=\"OK\",method=\"GetRubiGram\"} 1"));
  EXPECT_THAT(metrics, HasSubstr("rubi_rpc_requests_total{code=\"INVALID_ARGUMENT\",method="
                                 "\"EndActivity\"} 1"));
}

}  // namespace
}  // namespace rubi
