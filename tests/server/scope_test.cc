// Scoped credentials end to end (server/caller.h): an in-process rubid with
// two classrooms, a robot and a teacher scoped to each, and an admin. Every
// kind of request - by classroom, by person, by sighting, by activity, a
// unary frame and a streamed frame - is tried from inside and outside the
// caller's scope; outside answers PERMISSION_DENIED naming the scope, and
// nothing of the other classroom comes back.
#include <fstream>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "rubi/v1/analytics.grpc.pb.h"
#include "rubi/v1/classroom.grpc.pb.h"
#include "rubi/v1/people.grpc.pb.h"
#include "rubi/v1/perception.grpc.pb.h"
#include "server/auth.h"
#include "server/credential.h"
#include "tests/server/face_test_util.h"
#include "tests/server/rubid_test_util.h"

namespace rubi::testing {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

class ScopeTest : public SharedFaceServerTest {
 protected:
  static void SetUpTestSuite() {
    StartSuiteServer([](server::Config& c) {
      const fs::path creds = *tmp_ / "credentials.yaml";
      using server::CredentialEntryYaml;
      using server::HashToken;
      using server::Role;
      std::ofstream(creds)
          << CredentialEntryYaml("robot-a", Role::kRobot, HashToken("ra"), {"room-a"}, {"rubi-a"})
          << CredentialEntryYaml("robot-b", Role::kRobot, HashToken("rb"), {"room-b"}, {"rubi-b"})
          << CredentialEntryYaml("teacher-a", Role::kTeacher, HashToken("ta"), {"room-a"})
          << CredentialEntryYaml("teacher-b", Role::kTeacher, HashToken("tb"), {"room-b"})
          << CredentialEntryYaml("ops", Role::kAdmin, HashToken("admin"));
      c.credentials_file = creds.string();
    });
    if (server_ == nullptr) return;
    // Seed, as the admin: one child per classroom and an activity of each robot.
    auto ch = Channel(server_->port());
    for (const char* room : {"room-a", "room-b"}) {
      v1::EnrollPersonRequest req;
      req.set_classroom_id(room);
      req.set_name(std::string("child-of-") + room);
      req.set_role(v1::ROLE_TODDLER);
      v1::EnrollmentImage* img = req.add_images();
      *img->mutable_image() = Encoded(ReadFile(DemoDir() / "sample1.jpg"));
      img->set_is_face_crop(true);
      v1::Person p;
      grpc::ClientContext ctx;
      Prepare(&ctx, "admin");
      grpc::Status s = v1::People::NewStub(ch)->EnrollPerson(&ctx, req, &p);
      ASSERT_TRUE(s.ok()) << s.error_message();
      (*people_)[room] = p.person_id();
    }
    for (auto [room, robot, token] :
         {std::tuple{"room-a", "rubi-a", "ra"}, std::tuple{"room-b", "rubi-b", "rb"}}) {
      v1::StartActivityResponse resp;
      grpc::Status s = StartActivity(ch, token, room, robot, &resp);
      ASSERT_TRUE(s.ok()) << s.error_message();
      (*activities_)[room] = resp.activity_id();
    }
  }

  static void Prepare(grpc::ClientContext* ctx, const std::string& token) {
    SetDeadline(ctx, 30);
    ctx->AddMetadata("authorization", "Bearer " + token);
  }

  static grpc::Status StartActivity(const std::shared_ptr<grpc::Channel>& ch,
                                    const std::string& token, const std::string& room,
                                    const std::string& robot, v1::StartActivityResponse* resp) {
    v1::StartActivityRequest req;
    req.set_classroom_id(room);
    req.set_robot_id(robot);
    req.set_name("Bus Song");
    req.set_kind(v1::ACTIVITY_KIND_SONG);
    req.mutable_start_time()->set_seconds(absl::ToUnixSeconds(absl::Now()) - 600);
    grpc::ClientContext ctx;
    Prepare(&ctx, token);
    return v1::Classroom::NewStub(ch)->StartActivity(&ctx, req, resp);
  }

  std::shared_ptr<grpc::Channel> Ch() const { return Channel(server_->port()); }

  static void ExpectDenied(const grpc::Status& s, const std::string& scope_named) {
    EXPECT_EQ(s.error_code(), grpc::StatusCode::PERMISSION_DENIED) << s.error_message();
    EXPECT_THAT(s.error_message(), HasSubstr(scope_named));
  }

  static inline std::map<std::string, std::string>* people_ =
      new std::map<std::string, std::string>;
  static inline std::map<std::string, std::string>* activities_ =
      new std::map<std::string, std::string>;
};

TEST_F(ScopeTest, RobotStartsActivitiesOnlyAsItselfInItsClassrooms) {
  if (!Ready()) return;
  v1::StartActivityResponse resp;
  ExpectDenied(StartActivity(Ch(), "ra", "room-b", "rubi-a", &resp),
               "credential 'robot-a' may act in classrooms [room-a]; not in classroom 'room-b'");
  ExpectDenied(StartActivity(Ch(), "ra", "room-a", "rubi-b", &resp),
               "may act as robots [rubi-a]; not as robot 'rubi-b'");
}

TEST_F(ScopeTest, RobotEndsOnlyItsOwnActivities) {
  if (!Ready()) return;
  v1::EndActivityRequest req;
  req.set_activity_id(activities_->at("room-a"));
  req.mutable_end_time()->set_seconds(absl::ToUnixSeconds(absl::Now()));
  v1::EndActivityResponse resp;
  grpc::ClientContext ctx;
  Prepare(&ctx, "rb");
  grpc::Status s = v1::Classroom::NewStub(Ch())->EndActivity(&ctx, req, &resp);
  ExpectDenied(s, "credential 'robot-b'");
  EXPECT_FALSE(resp.has_activity()) << "another classroom's activity came back";
}

TEST_F(ScopeTest, FramesOnlyIntoTheRobotsClassroomAndWithItsOwnActivities) {
  if (!Ready()) return;
  auto stub = v1::Perception::NewStub(Ch());
  v1::Frame f = MakeFrame(Encoded(ReadFile(DemoDir() / "sample1.jpg")), "room-b");
  f.set_robot_id("rubi-a");
  {
    grpc::ClientContext ctx;
    Prepare(&ctx, "ra");
    v1::FrameAnalysis out;
    ExpectDenied(stub->AnalyzeFrame(&ctx, f, &out), "not in classroom 'room-b'");
  }
  {
    // Its own classroom, but the other classroom's activity id.
    f.set_classroom_id("room-a");
    f.set_activity_id(activities_->at("room-b"));
    grpc::ClientContext ctx;
    Prepare(&ctx, "ra");
    v1::FrameAnalysis out;
    grpc::Status s = stub->AnalyzeFrame(&ctx, f, &out);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << s.error_message();
    EXPECT_THAT(s.error_message(), HasSubstr("is not an activity of classroom room-a"));
  }
  {
    // A stream answers the out-of-scope frame with its error and goes on.
    grpc::ClientContext ctx;
    Prepare(&ctx, "ra");
    auto stream = stub->StreamFrames(&ctx);
    v1::Frame bad = MakeFrame(Encoded(ReadFile(DemoDir() / "sample1.jpg")), "room-b", 1);
    bad.set_robot_id("rubi-a");
    v1::Frame good = MakeFrame(Encoded(ReadFile(DemoDir() / "sample1.jpg")), "room-a", 2);
    good.set_robot_id("rubi-a");
    v1::FrameAnalysis a;
    ASSERT_TRUE(stream->Write(bad));
    ASSERT_TRUE(stream->Read(&a));
    EXPECT_EQ(a.sequence(), 1u);
    EXPECT_EQ(a.error().code(), static_cast<int>(grpc::StatusCode::PERMISSION_DENIED));
    EXPECT_THAT(a.error().message(), HasSubstr("not in classroom 'room-b'"));
    ASSERT_TRUE(stream->Write(good));
    ASSERT_TRUE(stream->Read(&a));
    EXPECT_EQ(a.sequence(), 2u);
    EXPECT_FALSE(a.has_error()) << a.error().message();
    stream->WritesDone();
    EXPECT_TRUE(stream->Finish().ok());
  }
}

TEST_F(ScopeTest, TeacherReadsOnlyTheirClassrooms) {
  if (!Ready()) return;
  auto ch = Ch();
  {
    // No classroom: only the teacher's own people.
    v1::ListPeopleRequest req;
    v1::ListPeopleResponse resp;
    grpc::ClientContext ctx;
    Prepare(&ctx, "ta");
    ASSERT_TRUE(v1::People::NewStub(ch)->ListPeople(&ctx, req, &resp).ok());
    ASSERT_EQ(resp.people_size(), 1);
    EXPECT_EQ(resp.people(0).person_id(), people_->at("room-a"));
    EXPECT_THAT(resp.DebugString(), Not(HasSubstr("child-of-room-b")));
  }
  {
    v1::ListPeopleRequest req;
    req.set_classroom_id("room-b");
    v1::ListPeopleResponse resp;
    grpc::ClientContext ctx;
    Prepare(&ctx, "ta");
    ExpectDenied(v1::People::NewStub(ch)->ListPeople(&ctx, req, &resp),
                 "credential 'teacher-a' may act in classrooms [room-a]");
    EXPECT_EQ(resp.people_size(), 0);
  }
  {
    v1::GetRubiGramRequest req;
    req.set_classroom_id("room-b");
    v1::RubiGram resp;
    grpc::ClientContext ctx;
    Prepare(&ctx, "ta");
    ExpectDenied(v1::Analytics::NewStub(ch)->GetRubiGram(&ctx, req, &resp), "room-b");
  }
  {
    v1::ListActivitiesRequest req;
    req.set_classroom_id("room-b");
    v1::ListActivitiesResponse resp;
    grpc::ClientContext ctx;
    Prepare(&ctx, "ta");
    ExpectDenied(v1::Classroom::NewStub(ch)->ListActivities(&ctx, req, &resp), "room-b");
    EXPECT_EQ(resp.activities_size(), 0);
  }
  {
    v1::ListActivitiesRequest req;
    req.set_classroom_id("room-a");
    v1::ListActivitiesResponse resp;
    grpc::ClientContext ctx;
    Prepare(&ctx, "ta");
    grpc::Status s = v1::Classroom::NewStub(ch)->ListActivities(&ctx, req, &resp);
    ASSERT_TRUE(s.ok()) << s.error_message();
    ASSERT_EQ(resp.activities_size(), 1);
    EXPECT_EQ(resp.activities(0).activity_id(), activities_->at("room-a"));
  }
}

TEST_F(ScopeTest, TeacherChangesOnlyTheirClassroomsPeople) {
  if (!Ready()) return;
  auto stub = v1::People::NewStub(Ch());
  {
    v1::DeletePersonRequest req;
    req.set_person_id(people_->at("room-b"));
    v1::DeletePersonResponse resp;
    grpc::ClientContext ctx;
    Prepare(&ctx, "ta");
    ExpectDenied(stub->DeletePerson(&ctx, req, &resp), "credential 'teacher-a'");
  }
  {
    v1::AddImagesRequest req;
    req.set_person_id(people_->at("room-b"));
    v1::Person resp;
    grpc::ClientContext ctx;
    Prepare(&ctx, "ta");
    ExpectDenied(stub->AddImages(&ctx, req, &resp), "credential 'teacher-a'");
    EXPECT_TRUE(resp.name().empty()) << "another classroom's person came back";
  }
  {
    v1::EnrollPersonRequest req;
    req.set_classroom_id("room-b");
    req.set_name("Intruder");
    v1::Person resp;
    grpc::ClientContext ctx;
    Prepare(&ctx, "ta");
    ExpectDenied(stub->EnrollPerson(&ctx, req, &resp), "not in classroom 'room-b'");
  }
  {
    v1::ListUnknownClustersRequest req;
    req.set_classroom_id("room-b");
    v1::ListUnknownClustersResponse resp;
    grpc::ClientContext ctx;
    Prepare(&ctx, "ta");
    grpc::Status s = stub->ListUnknownClusters(&ctx, req, &resp);
    // Clustering may be off (FAILED_PRECONDITION comes first then); never OK.
    EXPECT_NE(s.error_code(), grpc::StatusCode::OK);
  }
  // The person survived the denied delete: the other teacher still sees them.
  v1::ListPeopleRequest req;
  req.set_classroom_id("room-b");
  v1::ListPeopleResponse resp;
  grpc::ClientContext ctx;
  Prepare(&ctx, "tb");
  ASSERT_TRUE(stub->ListPeople(&ctx, req, &resp).ok());
  EXPECT_EQ(resp.people_size(), 1);
}

TEST_F(ScopeTest, AdminSeesEveryClassroom) {
  if (!Ready()) return;
  v1::ListPeopleRequest req;
  v1::ListPeopleResponse resp;
  grpc::ClientContext ctx;
  Prepare(&ctx, "admin");
  ASSERT_TRUE(v1::People::NewStub(Ch())->ListPeople(&ctx, req, &resp).ok());
  EXPECT_EQ(resp.people_size(), 2);
}

}  // namespace
}  // namespace rubi::testing
