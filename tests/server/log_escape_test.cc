// Client-supplied values in rubid's logs go through server::LogSafe
// (server/limits.h): escaped and cut, so a newline in a classroom_id cannot
// start a forged log line. Through rubid (face-api weights installed): an
// enrolment into a classroom whose id carries a newline and a fake log
// prefix produces exactly one log line, with the newline escaped. The log is
// captured with an ostream sink on spdlog's default logger.
#include <sstream>
#include <string>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_split.h"
#include "gtest/gtest.h"
#include "server/limits.h"
#include "spdlog/sinks/ostream_sink.h"
#include "spdlog/spdlog.h"
#include "tests/server/face_test_util.h"

namespace rubi {
namespace {

TEST(LogSafeTest, EscapesAndCuts) {
  EXPECT_EQ(server::LogSafe("room-1"), "room-1");
  EXPECT_EQ(server::LogSafe("room\n[info] x"), "room\\n[info] x");
  const std::string controls = server::LogSafe(std::string("a\0b\r\x1b[31m", 8));
  for (char c : controls) EXPECT_TRUE(c >= 0x20 && c < 0x7F) << controls;
  EXPECT_TRUE(absl::StrContains(controls, "\\r")) << controls;
  const std::string cut = server::LogSafe(std::string(1000, 'x'));
  EXPECT_EQ(cut, std::string(server::kMaxLogValueBytes, 'x') + "...(1000 bytes)");
  // Escaping cannot be used to exceed the bound by much: every byte becomes at most 4.
  EXPECT_LE(server::LogSafe(std::string(1000, '\n')).size(), 4 * server::kMaxLogValueBytes + 20);
}

class LogEscapeTest : public testing::SharedFaceServerTest {
 protected:
  void SetUp() override {
    SharedFaceServerTest::SetUp();
    if (!Ready()) return;
    sink_ = std::make_shared<spdlog::sinks::ostream_sink_mt>(out_);
    sink_->set_pattern("[%l] %v");
    spdlog::default_logger()->sinks().push_back(sink_);
    level_ = spdlog::get_level();
    spdlog::set_level(spdlog::level::info);
  }
  void TearDown() override {
    if (!sink_) return;
    auto& sinks = spdlog::default_logger()->sinks();
    sinks.erase(std::remove(sinks.begin(), sinks.end(), sink_), sinks.end());
    spdlog::set_level(level_);
  }
  std::vector<std::string> Lines() {
    spdlog::default_logger()->flush();
    std::vector<std::string> lines = absl::StrSplit(out_.str(), '\n', absl::SkipEmpty());
    return lines;
  }

  std::ostringstream out_;
  std::shared_ptr<spdlog::sinks::ostream_sink_mt> sink_;
  spdlog::level::level_enum level_ = spdlog::level::info;
};

TEST_F(LogEscapeTest, NewlineInClassroomIdDoesNotForgeALine) {
  if (!Ready()) return;
  const std::string forged = "[info] deleted p_1 with 9 feature(s) and 9 sighting(s)";
  const std::string room = "room-log\n" + forged;
  v1::EnrollPersonRequest req;
  req.set_classroom_id(room);
  req.set_name("Ann");
  req.set_role(v1::ROLE_TODDLER);
  v1::EnrollmentImage* img = req.add_images();
  *img->mutable_image() = testing::Encoded(testing::ReadFile(testing::DemoDir() / "sample1.jpg"));
  img->set_is_face_crop(true);  // one face by definition: no detector involved
  auto people = v1::People::NewStub(testing::Channel(server_->port()));
  grpc::ClientContext ctx;
  v1::Person person;
  grpc::Status s = people->EnrollPerson(&ctx, req, &person);
  ASSERT_TRUE(s.ok()) << s.error_message();

  int enrolled = 0;
  for (const std::string& line : Lines()) {
    EXPECT_FALSE(absl::StartsWith(line, forged)) << "forged line: " << line;
    if (absl::StrContains(line, "enrolled " + person.person_id())) {
      ++enrolled;
      EXPECT_TRUE(absl::StrContains(line, "classroom room-log\\n[info] deleted p_1")) << line;
    }
  }
  EXPECT_EQ(enrolled, 1) << out_.str();
}

}  // namespace
}  // namespace rubi
