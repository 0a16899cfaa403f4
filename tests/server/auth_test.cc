// server/auth.h and server/credential.h without a daemon: token hashing,
// the credentials file's parse errors (exact messages), the role table and
// Authenticator::CheckHeader's codes and messages.
#include "server/auth.h"

#include "absl/strings/ascii.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace rubi::server {
namespace {

using ::testing::HasSubstr;

// sha256("abc"), FIPS 180-2 appendix B.1.
constexpr char kAbcSha256[] = "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad";
// sha256("robot-token") and sha256("teacher-token"), from `printf %s ... | sha256sum`.
constexpr char kRobotSha[] = "c695a47faa4355012282e5937c59c7cfa15c0adcf8967b75d528925437614256";
constexpr char kTeacherSha[] = "6bda28a910ede06aa69bc91eb0b2c6f407577903d00817e77af1e5c963ce184e";

TEST(CredentialTest, HashesAndHex) {
  EXPECT_EQ(ToHex(HashToken("abc")), kAbcSha256);
  EXPECT_EQ(ToHex(HashToken("")),
            "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  auto parsed = ParseSha256Hex(absl::AsciiStrToUpper(kAbcSha256));
  ASSERT_TRUE(parsed.ok()) << parsed.status();
  EXPECT_EQ(*parsed, HashToken("abc"));
  EXPECT_EQ(ParseSha256Hex("abcd").status().message(),
            "token_sha256 must be 64 hex digits, got 4 characters");
  std::string bad(kAbcSha256);
  bad[10] = 'g';
  EXPECT_EQ(ParseSha256Hex(bad).status().message(),
            "token_sha256 has a non-hex character at position 11");
}

TEST(CredentialTest, NewTokensAreFreshHex) {
  auto a = NewToken(), b = NewToken();
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->size(), 64u);
  EXPECT_TRUE(ParseSha256Hex(*a).ok());  // 64 hex digits
  EXPECT_NE(*a, *b);
}

TEST(CredentialTest, EntryYamlParsesBack) {
  const std::string yaml = CredentialEntryYaml("robot-1", Role::kRobot, HashToken("abc"));
  EXPECT_EQ(yaml,
            std::string("- {name: \"robot-1\", role: robot, token_sha256: ") + kAbcSha256 + "}\n");
  auto creds = ParseCredentials(yaml, "c.yaml");
  ASSERT_TRUE(creds.ok()) << creds.status();
  ASSERT_EQ(creds->size(), 1u);
  EXPECT_EQ((*creds)[0].name, "robot-1");
  EXPECT_EQ((*creds)[0].role, Role::kRobot);
  EXPECT_EQ((*creds)[0].token_sha256, HashToken("abc"));
}

TEST(CredentialTest, ScopedEntriesParseBackAndAdmitWithTheirScope) {
  const std::string yaml =
      CredentialEntryYaml("rubi-1", Role::kRobot, HashToken("r"), {"room-1", "room-2"},
                          {"rubi-1"}) +
      CredentialEntryYaml("ms-lee", Role::kTeacher, HashToken("t"), {"room-1"}) +
      "- name: old-robot\n  role: robot\n  token_sha256: " + kAbcSha256 + "\n";
  auto creds = ParseCredentials(yaml, "c.yaml");
  ASSERT_TRUE(creds.ok()) << creds.status();
  ASSERT_EQ(creds->size(), 3u);
  EXPECT_EQ((*creds)[0].classrooms, (std::set<std::string>{"room-1", "room-2"}));
  EXPECT_EQ((*creds)[0].robots, (std::set<std::string>{"rubi-1"}));
  EXPECT_EQ((*creds)[1].classrooms, (std::set<std::string>{"room-1"}));
  EXPECT_TRUE((*creds)[2].classrooms.empty());  // unscoped: all, with a startup warning

  auto auth = Authenticator::FromCredentials(*std::move(creds), nullptr);
  const std::string bearer = "Bearer t";
  auto teacher = auth->AdmitHeader(&bearer, Audience::kTeacher, "rubi.v1.People/ListPeople");
  ASSERT_TRUE(teacher.ok()) << teacher.status();
  EXPECT_EQ(teacher->name(), "ms-lee");
  EXPECT_TRUE(teacher->CheckClassroom("room-1").ok());
  EXPECT_EQ(teacher->CheckClassroom("room-9").message(),
            "credential 'ms-lee' may act in classrooms [room-1]; not in classroom 'room-9'");
  // A forged line in the requested id is escaped in the message.
  EXPECT_EQ(teacher->CheckClassroom("x\ny").message(),
            "credential 'ms-lee' may act in classrooms [room-1]; not in classroom 'x\\ny'");
  const std::string robot_bearer = "Bearer r";
  auto robot = auth->AdmitHeader(&robot_bearer, Audience::kRobot, "rubi.v1.Perception/X");
  ASSERT_TRUE(robot.ok());
  EXPECT_TRUE(robot->CheckRobot("rubi-1").ok());
  EXPECT_EQ(robot->CheckRobot("rubi-2").code(), absl::StatusCode::kPermissionDenied);
  const std::string old_bearer = "Bearer abc";
  auto old = auth->AdmitHeader(&old_bearer, Audience::kRobot, "rubi.v1.Perception/X");
  ASSERT_TRUE(old.ok());
  EXPECT_TRUE(old->CheckClassroom("anything").ok());
  EXPECT_TRUE(old->CheckRobot("anyone").ok());
}

TEST(CredentialTest, BadScopesAreRefusedNamingTheEntry) {
  const std::string h = kAbcSha256;
  auto message = [](const std::string& yaml) {
    return std::string(ParseCredentials(yaml, "c.yaml").status().message());
  };
  EXPECT_EQ(message("- {name: ops, role: admin, token_sha256: " + h + ", classrooms: [r]}"),
            "c.yaml: entry 1 (name 'ops'): an admin acts on every classroom; remove 'classrooms' "
            "/ 'robots' or use role teacher");
  EXPECT_EQ(message("- {name: t, role: teacher, token_sha256: " + h + ", robots: [r]}"),
            "c.yaml: entry 1 (name 't'): 'robots' applies to robot credentials only");
  EXPECT_EQ(message("- {name: t, role: teacher, token_sha256: " + h + ", classrooms: []}"),
            "c.yaml: entry 1 (name 't'): 'classrooms' is an empty list; omit the key for all, or "
            "name at least one");
  EXPECT_THAT(message("- {name: t, role: teacher, token_sha256: " + h + ", classrooms: [\"a b\"]}"),
              HasSubstr("'classrooms' has an id with a character other than"));
  EXPECT_THAT(message("- {name: t, role: teacher, token_sha256: " + h + ", classrooms: {a: 1}}"),
              HasSubstr("'classrooms' must be an id or a list of ids"));
}

TEST(CredentialTest, RoleTable) {
  EXPECT_TRUE(Admits(Audience::kRobot, Role::kRobot));
  EXPECT_FALSE(Admits(Audience::kRobot, Role::kTeacher));
  EXPECT_TRUE(Admits(Audience::kRobot, Role::kAdmin));
  EXPECT_FALSE(Admits(Audience::kTeacher, Role::kRobot));
  EXPECT_TRUE(Admits(Audience::kTeacher, Role::kTeacher));
  EXPECT_TRUE(Admits(Audience::kTeacher, Role::kAdmin));
  for (Role r : {Role::kRobot, Role::kTeacher, Role::kAdmin}) {
    EXPECT_TRUE(Admits(Audience::kAnyRole, r));
    EXPECT_EQ(*ParseRole(RoleName(r)), r);
  }
  EXPECT_EQ(ParseRole("Robot").status().message(),
            "role 'Robot' is not one of robot, teacher, admin");
}

std::string Entry(const std::string& name, const std::string& role, const std::string& sha) {
  return "- {name: " + name + ", role: " + role + ", token_sha256: " + sha + "}\n";
}

TEST(CredentialsFileTest, ParseErrorsNameEntryAndKey) {
  auto err = [](const std::string& text) {
    auto c = ParseCredentials(text, "creds.yaml");
    EXPECT_FALSE(c.ok());
    EXPECT_EQ(c.status().code(), absl::StatusCode::kInvalidArgument);
    return std::string(c.status().message());
  };
  EXPECT_EQ(err("name: x\n"),
            "creds.yaml: must be a YAML list of {name, role, token_sha256} entries (rubictl "
            "credential new prints one)");
  EXPECT_EQ(err("[]\n"),
            "creds.yaml: has no credentials; add one with `rubictl credential new --name N "
            "--role R`");
  EXPECT_EQ(err(Entry("a", "robot", kAbcSha256) + "- 5\n"),
            "creds.yaml: entry 2: must be a mapping with keys name, role, token_sha256");
  EXPECT_EQ(err(Entry("a", "robo", kAbcSha256)),
            "creds.yaml: entry 1 (name 'a'): role 'robo' is not one of robot, teacher, admin");
  EXPECT_EQ(err("- {name: a, role: robot}\n"),
            "creds.yaml: entry 1 (name 'a'): 'token_sha256' is missing or empty");
  EXPECT_EQ(
      err("- {name: a, role: robot, token: x, token_sha256: " + std::string(kAbcSha256) + "}\n"),
      "creds.yaml: entry 1 (name 'a'): unknown key 'token' (valid: name, role, "
      "token_sha256, classrooms, robots)");
  EXPECT_EQ(err(Entry("a", "robot", "abc")),
            "creds.yaml: entry 1 (name 'a'): token_sha256 must be 64 hex digits, got 3 "
            "characters");
  EXPECT_EQ(err(Entry("a", "robot", kAbcSha256) + Entry("a", "admin", kRobotSha)),
            "creds.yaml: entry 2 (name 'a'): the name is used by an earlier entry");
  EXPECT_EQ(err(Entry("a", "robot", kAbcSha256) + Entry("b", "admin", kAbcSha256)),
            "creds.yaml: entry 2 (name 'b'): token_sha256 equals an earlier entry's (one token "
            "per credential)");
  EXPECT_THAT(err("- {name: a\n"), HasSubstr("creds.yaml: "));
}

TEST(CredentialsFileTest, MissingFileIsNotFound) {
  auto a = Authenticator::FromFile("/nonexistent/creds.yaml", nullptr);
  EXPECT_EQ(a.status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(a.status().message(),
            "cannot read credentials file /nonexistent/creds.yaml (auth.credentials_file / "
            "--credentials-file)");
}

class CheckHeaderTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto creds = ParseCredentials(
        Entry("robot-1", "robot", kRobotSha) + Entry("teacher-1", "teacher", kTeacherSha), "c");
    ASSERT_TRUE(creds.ok()) << creds.status();
    auth_ = Authenticator::FromCredentials(*std::move(creds), &metrics_);
  }
  absl::Status Check(const std::string* header, Audience audience) {
    return auth_->CheckHeader(header, audience, "rubi.v1.People/ListPeople");
  }
  Metrics metrics_;
  std::unique_ptr<Authenticator> auth_;
};

TEST_F(CheckHeaderTest, CodesAndMessages) {
  absl::Status s = Check(nullptr, Audience::kTeacher);
  EXPECT_EQ(s.code(), absl::StatusCode::kUnauthenticated);
  EXPECT_EQ(s.message(),
            "rubi.v1.People/ListPeople needs credentials: missing 'authorization: Bearer <token>' "
            "metadata");
  const std::string basic = "Basic robot-token";
  EXPECT_EQ(Check(&basic, Audience::kTeacher).code(), absl::StatusCode::kUnauthenticated);
  const std::string unknown = "Bearer nope";
  s = Check(&unknown, Audience::kTeacher);
  EXPECT_EQ(s.code(), absl::StatusCode::kUnauthenticated);
  EXPECT_EQ(s.message(),
            "rubi.v1.People/ListPeople: unknown token (not in rubid's credentials "
            "file)");
  const std::string robot = "Bearer robot-token";
  s = Check(&robot, Audience::kTeacher);
  EXPECT_EQ(s.code(), absl::StatusCode::kPermissionDenied);
  EXPECT_EQ(s.message(),
            "credential 'robot-1' has role robot; rubi.v1.People needs teacher or admin");
  EXPECT_TRUE(Check(&robot, Audience::kRobot).ok());
  EXPECT_TRUE(Check(&robot, Audience::kAnyRole).ok());
  const std::string teacher = "bearer teacher-token";  // the scheme is case-insensitive
  EXPECT_TRUE(Check(&teacher, Audience::kTeacher).ok());
  EXPECT_EQ(Check(&teacher, Audience::kRobot).code(), absl::StatusCode::kPermissionDenied);

  const std::string scrape = metrics_.Scrape();
  EXPECT_THAT(scrape, HasSubstr("rubi_auth_denied_total{reason=\"missing\"} 2"));
  EXPECT_THAT(scrape, HasSubstr("rubi_auth_denied_total{reason=\"unknown_token\"} 1"));
  EXPECT_THAT(scrape, HasSubstr("rubi_auth_denied_total{reason=\"role\"} 2"));
}

TEST(OpenAuthenticatorTest, ChecksNothing) {
  auto open = Authenticator::Open();
  EXPECT_FALSE(open->enabled());
  EXPECT_TRUE(open->CheckHeader(nullptr, Audience::kTeacher, "rubi.v1.People/ListPeople").ok());
}

}  // namespace
}  // namespace rubi::server
