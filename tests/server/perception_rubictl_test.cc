// rubictl enroll / analyze against a real rubid child process (file store):
// a folder of per-person sub-folders of ORL PGM crops is enrolled, the
// enrolment survives a daemon restart, and analyze prints each face with its
// box, identity and expressions.
#include <cstdio>
#include <memory>

#include "absl/strings/str_cat.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/server/face_test_util.h"

namespace rubi::testing {
namespace {

using ::testing::HasSubstr;

TEST(RubictlFacesTest, EnrollFolderThenAnalyze) {
  RUBI_SKIP_WITHOUT_FACE_MODELS();
  if (!fs::exists(OrlDir() / "s1" / "1.pgm")) GTEST_SKIP() << "ORL not found under " << OrlDir();
  fs::path tmp = MakeTempDir("rubictl_faces_");
  fs::path model = WriteTestModel(tmp);
  fs::path folder = tmp / "people";
  for (const char* s : {"s1", "s2", "s3"}) {
    fs::create_directories(folder / s);
    for (int i = 1; i <= 5; ++i) {
      fs::copy_file(OrlDir() / s / (std::to_string(i) + ".pgm"),
                    folder / s / (std::to_string(i) + ".pgm"));
    }
  }
  fs::create_directories(folder / "nobody");  // no images: reported, others still enrolled
  std::string held_out;
  for (int s = 1; s <= 3; ++s) {
    for (int i = 6; i <= 10; ++i) {
      fs::path p = tmp / absl::StrCat("s", s, "-held-out-", i, ".png");
      cv::imwrite(p.string(), InCanvas(OrlImage(s, i)));
      held_out += " " + p.string();
    }
  }
  const std::vector<std::string> flags = {
      "--model-dir",   model.string(),        "--store",        (tmp / "rubi.db").string(),
      "--faceapi-dir", FaceApiDir().string(), "--face-workers", "1"};
  std::string enroll_out;
  {
    RubidProcess rubid;
    rubid.Start(flags);
    ASSERT_GT(rubid.port(), 0);
    auto [rc, out] = RunCommand(absl::StrCat(RUBICTL_PATH, " --target 127.0.0.1:", rubid.port(),
                                             " --timeout 60 enroll --classroom room-ctl --folder ",
                                             folder.string(), " --crops --role toddler"));
    EXPECT_EQ(rc, 1) << out;  // "nobody" failed
    EXPECT_THAT(out, HasSubstr("enrolled s1 as p_1 in room-ctl (5 images)"));
    EXPECT_THAT(out, HasSubstr("enrolled s3 as p_3 in room-ctl (5 images)"));
    EXPECT_THAT(out, HasSubstr("nobody: no image files, skipped"));
    EXPECT_THAT(out, HasSubstr("3 enrolled, 1 failed"));
    // Names are personal data: not in the daemon's info log.
    EXPECT_THAT(rubid.Stderr(), ::testing::Not(HasSubstr("s2")));
  }
  // A restarted daemon on the same store still knows them.
  RubidProcess rubid;
  rubid.Start(flags);
  auto [rc, out] = RunCommand(absl::StrCat(RUBICTL_PATH, " --target 127.0.0.1:", rubid.port(),
                                           " --timeout 60 analyze --classroom room-ctl", held_out,
                                           " ", (DemoDir() / "sample1.jpg").string()));
  EXPECT_EQ(rc, 0) << out;
  EXPECT_THAT(out, HasSubstr("s2-held-out-6.png: 276x336, "));
  // The detector finds the face in most held-out crops; those are named.
  EXPECT_THAT(out, ::testing::ContainsRegex("identity s[123] \\(p_[123]\\) confidence"));
  EXPECT_THAT(out, HasSubstr("sample1.jpg: "));
  EXPECT_THAT(out, HasSubstr("identity unknown"));
  EXPECT_THAT(out, ::testing::ContainsRegex("expressions [a-z]+ [01]\\.[0-9][0-9]"));

  auto [rc2, out2] =
      RunCommand(absl::StrCat(RUBICTL_PATH, " --target 127.0.0.1:", rubid.port(),
                              " analyze --classroom room-ctl ", (tmp / "nope.jpg").string()));
  EXPECT_EQ(rc2, 1);
  EXPECT_THAT(out2, HasSubstr("cannot read"));
  fs::remove_all(tmp);
}

}  // namespace
}  // namespace rubi::testing
