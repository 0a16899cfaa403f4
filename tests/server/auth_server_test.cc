// Credentials end to end: an in-process rubid on 127.0.0.1:0 started with a
// credentials file (robot, teacher, admin), called over real gRPC with and
// without `authorization: Bearer <token>` (raw stubs, and RubiClient's
// ClientOptions::token), plus the startup rule for a daemon without
// credentials.
#include <fstream>

#include "client/rubi_client.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "rubi/v1/analytics.grpc.pb.h"
#include "rubi/v1/classroom.grpc.pb.h"
#include "rubi/v1/people.grpc.pb.h"
#include "rubi/v1/perception.grpc.pb.h"
#include "server/credential.h"
#include "server/model_registry.h"
#include "server/rubid_server.h"
#include "tests/server/inprocess_rubid.h"
#include "tests/server/rubid_test_util.h"

namespace rubi::testing {
namespace {

using ::testing::HasSubstr;

class AuthServerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = MakeTempDir("rubi_auth_");
    const fs::path creds = dir_ / "credentials.yaml";
    std::ofstream(creds) << server::CredentialEntryYaml("robot-1", server::Role::kRobot,
                                                        server::HashToken("robot-token"))
                         << server::CredentialEntryYaml("teacher-1", server::Role::kTeacher,
                                                        server::HashToken("teacher-token"))
                         << server::CredentialEntryYaml("ops", server::Role::kAdmin,
                                                        server::HashToken("admin-token"));
    server::Config c = InProcessConfig();
    c.credentials_file = creds.string();
    auto s = StartInProcess(c);
    ASSERT_TRUE(s.ok()) << s.status();
    server_ = *std::move(s);
    channel_ = grpc::CreateChannel("127.0.0.1:" + std::to_string(server_->port()),
                                   grpc::InsecureChannelCredentials());
  }
  void TearDown() override {
    server_.reset();
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }

  // A context with a deadline and, unless empty, the bearer token.
  static void Prepare(grpc::ClientContext* ctx, const std::string& token) {
    SetDeadline(ctx);
    if (!token.empty()) ctx->AddMetadata("authorization", "Bearer " + token);
  }

  grpc::Status ListPeople(const std::string& token) {
    auto stub = v1::People::NewStub(channel_);
    grpc::ClientContext ctx;
    Prepare(&ctx, token);
    v1::ListPeopleRequest req;
    v1::ListPeopleResponse resp;
    return stub->ListPeople(&ctx, req, &resp);
  }

  // Opens StreamFrames, half-closes at once and returns the final status.
  grpc::Status EmptyFrameStream(const std::string& token) {
    auto stub = v1::Perception::NewStub(channel_);
    grpc::ClientContext ctx;
    Prepare(&ctx, token);
    auto stream = stub->StreamFrames(&ctx);
    stream->WritesDone();
    v1::FrameAnalysis a;
    while (stream->Read(&a)) {
    }
    return stream->Finish();
  }

  grpc::Status ModelInfo(const std::string& token) {
    auto stub = v1::ActiveRecognition::NewStub(channel_);
    grpc::ClientContext ctx;
    Prepare(&ctx, token);
    v1::GetModelInfoRequest req;
    v1::GetModelInfoResponse resp;
    return stub->GetModelInfo(&ctx, req, &resp);
  }

  fs::path dir_;
  std::unique_ptr<server::RubidServer> server_;
  std::shared_ptr<grpc::Channel> channel_;
};

TEST_F(AuthServerTest, NoTokenAndUnknownTokenAreUnauthenticated) {
  grpc::Status s = ListPeople("");
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_THAT(s.error_message(), HasSubstr("missing 'authorization: Bearer <token>' metadata"));
  s = ListPeople("not-a-token");
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_THAT(s.error_message(), HasSubstr("unknown token"));
  EXPECT_EQ(ModelInfo("").error_code(), grpc::StatusCode::UNAUTHENTICATED);
}

TEST_F(AuthServerTest, RolesDecidePerService) {
  grpc::Status s = ListPeople("robot-token");
  EXPECT_EQ(s.error_code(), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_EQ(s.error_message(),
            "credential 'robot-1' has role robot; rubi.v1.People needs teacher or admin");
  EXPECT_TRUE(ListPeople("teacher-token").ok());
  EXPECT_TRUE(ListPeople("admin-token").ok());
  // Read-only model info: any role.
  EXPECT_TRUE(ModelInfo("robot-token").ok());
  EXPECT_TRUE(ModelInfo("teacher-token").ok());
}

TEST_F(AuthServerTest, StreamsFinishAtOnceWhenDenied) {
  EXPECT_TRUE(EmptyFrameStream("robot-token").ok());
  grpc::Status s = EmptyFrameStream("teacher-token");
  EXPECT_EQ(s.error_code(), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_EQ(s.error_message(),
            "credential 'teacher-1' has role teacher; rubi.v1.Perception needs robot or admin");
  EXPECT_EQ(EmptyFrameStream("").error_code(), grpc::StatusCode::UNAUTHENTICATED);

  // StreamEpisode: a denied stream never reads the client's start.
  auto stub = v1::ActiveRecognition::NewStub(channel_);
  grpc::ClientContext ctx;
  Prepare(&ctx, "teacher-token");
  auto stream = stub->StreamEpisode(&ctx);
  stream->WritesDone();
  v1::EpisodeStreamResponse resp;
  EXPECT_FALSE(stream->Read(&resp));
  EXPECT_EQ(stream->Finish().error_code(), grpc::StatusCode::PERMISSION_DENIED);
}

TEST_F(AuthServerTest, SyncServicesAreChecked) {
  auto classroom = v1::Classroom::NewStub(channel_);
  {
    grpc::ClientContext ctx;
    Prepare(&ctx, "teacher-token");
    v1::StartActivityRequest req;  // invalid, but the role is checked first
    v1::StartActivityResponse resp;
    EXPECT_EQ(classroom->StartActivity(&ctx, req, &resp).error_code(),
              grpc::StatusCode::PERMISSION_DENIED);
  }
  {
    grpc::ClientContext ctx;
    Prepare(&ctx, "robot-token");
    v1::StartActivityRequest req;  // past the check: the empty request is refused
    v1::StartActivityResponse resp;
    EXPECT_EQ(classroom->StartActivity(&ctx, req, &resp).error_code(),
              grpc::StatusCode::INVALID_ARGUMENT);
  }
  auto analytics = v1::Analytics::NewStub(channel_);
  grpc::ClientContext ctx;
  Prepare(&ctx, "robot-token");
  v1::GetRubiGramRequest req;
  v1::RubiGram resp;
  grpc::Status s = analytics->GetRubiGram(&ctx, req, &resp);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_THAT(s.error_message(), HasSubstr("rubi.v1.Analytics needs teacher or admin"));
}

TEST_F(AuthServerTest, HealthNeedsNoTokenAndRubiClientSendsOne) {
  client::ClientOptions open;
  open.target = "127.0.0.1:" + std::to_string(server_->port());
  client::RubiClient anonymous(open);
  auto health = anonymous.Health();
  ASSERT_TRUE(health.ok()) << health.status();
  EXPECT_EQ(*health, client::HealthStatus::kServing);
  EXPECT_EQ(anonymous.ListPeople().status().code(), absl::StatusCode::kUnauthenticated);

  client::ClientOptions teacher = open;
  teacher.token = "teacher-token";
  EXPECT_TRUE(client::RubiClient(teacher).ListPeople().ok());
  client::ClientOptions robot = open;
  robot.token = "robot-token";
  client::RubiClient robot_client(robot);
  EXPECT_EQ(robot_client.ListPeople().status().code(), absl::StatusCode::kPermissionDenied);
  EXPECT_TRUE(robot_client.GetModelInfo().ok());

  const std::string scrape = server_->metrics().Scrape();
  EXPECT_THAT(scrape, HasSubstr("rubi_auth_denied_total{reason=\"missing\"} 1"));
  EXPECT_THAT(scrape, HasSubstr("rubi_auth_denied_total{reason=\"role\"} 1"));
}

TEST(AuthStartupTest, NoCredentialsOnlyOnLoopback) {
  server::Config c = InProcessConfig();
  c.listen = "0.0.0.0:0";
  auto s = StartInProcess(c);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(s.status().message(), HasSubstr("Set auth.credentials_file"));
  c.allow_unauthenticated = true;
  s = StartInProcess(c);
  ASSERT_TRUE(s.ok()) << s.status();
  (*s)->Shutdown();

  c = InProcessConfig();
  c.credentials_file = "/nonexistent/credentials.yaml";
  EXPECT_EQ(StartInProcess(c).status().code(), absl::StatusCode::kNotFound);
}

// ListActivities is the dashboard's (classroom.proto: teacher credentials);
// no robot code calls it - a robot learns its activity id from
// StartActivity - so a robot token is refused.
TEST_F(AuthServerTest, ListActivitiesIsForTeachers) {
  auto classroom = v1::Classroom::NewStub(channel_);
  auto list = [&](const std::string& token) {
    grpc::ClientContext ctx;
    Prepare(&ctx, token);
    v1::ListActivitiesRequest req;
    req.set_classroom_id("room-1");
    v1::ListActivitiesResponse resp;
    return classroom->ListActivities(&ctx, req, &resp);
  };
  grpc::Status s = list("robot-token");
  EXPECT_EQ(s.error_code(), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_EQ(s.error_message(),
            "credential 'robot-1' has role robot; rubi.v1.Classroom needs teacher or admin");
  // Teachers and admins pass the role check (the classroom is unknown here).
  EXPECT_EQ(list("teacher-token").error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_EQ(list("admin-token").error_code(), grpc::StatusCode::NOT_FOUND);
}

}  // namespace
}  // namespace rubi::testing
