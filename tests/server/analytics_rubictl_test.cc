// `rubictl analytics` against a real rubid: three ended songs, two children
// (Ann in all three, Bob in the first two), joy counts 1, 2, 3. Checks the
// printed tables' values and the --csv files, and that a daemon refusal is
// exit code 1 with the daemon's message.
#include <cstdlib>
#include <fstream>
#include <string>
#include <vector>

#include "absl/time/clock.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "rubi/v1/classroom.grpc.pb.h"
#include "server/store/sqlite_store.h"
#include "tests/server/rubid_test_util.h"

namespace rubi {
namespace {

using ::testing::HasSubstr;
namespace fs = std::filesystem;

constexpr int64_t kT0 = 1700000000;

std::string Slurp(const fs::path& p) {
  std::ifstream in(p);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

class AnalyticsRubictlTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const std::string store_path = (rubid_.dir() / "rubi.db").string();
    std::vector<int64_t> people;
    {
      auto store = server::SqliteStore::OpenFile(store_path);
      ASSERT_TRUE(store.ok()) << store.status();
      for (const char* name : {"Ann", "Bob"}) {
        auto p = (*store)->AddPerson("room", name, "toddler", "deep", {}, absl::Now());
        ASSERT_TRUE(p.ok()) << p.status();
        people.push_back(p->id);
      }
    }
    rubid_.Start({"--model-dir", testing::WriteTestModel(rubid_.dir()).string(), "--store",
                  store_path, "--faces", "false", "--log-level", "warn"});
    ASSERT_GT(rubid_.port(), 0);
    auto stub = v1::Classroom::NewStub(grpc::CreateChannel(
        "127.0.0.1:" + std::to_string(rubid_.port()), grpc::InsecureChannelCredentials()));
    std::vector<server::SightingRecord> rows;
    const char* names[] = {"Bus Song", "Blocks", "Bubbles"};
    for (int a = 0; a < 3; ++a) {
      v1::StartActivityRequest start;
      start.set_classroom_id("room");
      start.set_robot_id("r1");
      start.set_name(names[a]);
      start.set_kind(v1::ACTIVITY_KIND_SONG);
      start.mutable_start_time()->set_seconds(kT0 + 100 * a);
      v1::StartActivityResponse started;
      grpc::ClientContext c1;
      ASSERT_TRUE(stub->StartActivity(&c1, start, &started).ok());
      v1::EndActivityRequest end;
      end.set_activity_id(started.activity_id());
      end.mutable_end_time()->set_seconds(kT0 + 100 * a + 60);
      v1::EndActivityResponse ended;
      grpc::ClientContext c2;
      ASSERT_TRUE(stub->EndActivity(&c2, end, &ended).ok());
      for (int k = 0; k < 4; ++k) {
        if (a == 2 && k % 2 == 1) continue;  // Bob skips Bubbles
        server::SightingRecord r;
        r.person_id = people[k % 2];
        r.classroom = "room";
        r.robot = "r1";
        r.camera = "cam";
        r.activity_id = started.activity_id();
        r.capture_time = absl::FromUnixSeconds(kT0 + 100 * a + 10 + k);
        r.expressions[3] = k <= a ? 0.99f : 0.2f;
        rows.push_back(r);
      }
    }
    auto store = server::SqliteStore::OpenFile(store_path);
    ASSERT_TRUE(store.ok()) << store.status();
    ASSERT_TRUE((*store)->AddSightings(rows).ok());
  }

  int Rubictl(const std::string& args, std::string* out) {
    const fs::path log = rubid_.dir() / "rubictl.txt";
    const std::string cmd = std::string(RUBICTL_PATH) +
                            " --target 127.0.0.1:" + std::to_string(rubid_.port()) + " analytics " +
                            args + " > " + log.string() + " 2>&1";
    const int rc = std::system(cmd.c_str());
    *out = Slurp(log);
    return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
  }

  testing::RubidProcess rubid_;
};

TEST_F(AnalyticsRubictlTest, RubiGramTableAndCsv) {
  const fs::path csv = rubid_.dir() / "gram.csv";
  std::string out;
  ASSERT_EQ(Rubictl("rubigram --classroom room --csv " + csv.string(), &out), 0) << out;
  EXPECT_THAT(out, HasSubstr("3 intervals, 180.0 s"));
  // Ann in 3/3, Bob in 2/3, together 2/3: chance-corrected 2/3 - 1 * 2/3 = 0.
  EXPECT_EQ(Slurp(csv),
            "kind,a,b,p,chance_corrected,intervals,seconds\n"
            "node,Ann,,1.0000,,3,180.0\n"
            "node,Bob,,0.6667,,2,120.0\n"
            "edge,Ann,Bob,0.6667,0.0000,2,120.0\n");
}

TEST_F(AnalyticsRubictlTest, PreferencesCompareAndRefusal) {
  const fs::path csv = rubid_.dir() / "prefs.csv";
  std::string out;
  ASSERT_EQ(Rubictl("preferences --classroom room --csv " + csv.string(), &out), 0) << out;
  const std::string prefs = Slurp(csv);
  // Bubbles: 2 faces, both joyful (k = 0, 2 <= 2): normalised 1, ranked first.
  EXPECT_THAT(prefs, HasSubstr("\nBubbles,1,60.0,2,2,1.0000,2.0000,3.0,2.5\n")) << prefs;
  EXPECT_THAT(prefs, HasSubstr("\nBus Song,1,60.0,4,1,0.2500,1.0000,1.0,1.0\n")) << prefs;

  const fs::path ratings = rubid_.dir() / "ratings.json";
  std::ofstream(ratings) << R"({"judges": [{"judge": "T1", "ranks": )"
                         << R"({"Bus Song": 1, "Blocks": 2, "Bubbles": 3}}]})";
  ASSERT_EQ(Rubictl("compare --classroom room --ratings " + ratings.string(), &out), 0) << out;
  // Raw joy counts (2, 2, 1) in name order vs ranks (2, 3, 1): r = 0.8660.
  EXPECT_THAT(out, HasSubstr("joy")) << out;
  EXPECT_THAT(out, HasSubstr("0.866")) << out;

  std::ofstream(ratings) << R"({"judges": [{"judge": "T1", "ranks": {"Bus Song": 1}}]})";
  EXPECT_EQ(Rubictl("compare --classroom room --ratings " + ratings.string(), &out), 1);
  EXPECT_THAT(out, HasSubstr("at least 3")) << out;
  std::ofstream(ratings) << "not json";
  EXPECT_EQ(Rubictl("compare --classroom room --ratings " + ratings.string(), &out), 2);
  EXPECT_THAT(out, HasSubstr("--ratings")) << out;
}

TEST_F(AnalyticsRubictlTest, TimelineCsvAndUnknownActivity) {
  const fs::path csv = rubid_.dir() / "timeline.csv";
  std::string out;
  ASSERT_EQ(Rubictl("timeline --classroom room --activity 'Bus Song' --bin 5 --csv " + csv.string(),
                    &out),
            0)
      << out;
  // One trial; its four sightings at 10-13 s fall in bin [10, 15): joy
  // (0.99 + 3 x 0.2) / 4 = 0.3975.
  const std::string timeline = Slurp(csv);
  EXPECT_THAT(timeline, HasSubstr("start_s,mean,std,trials,trials_running,sightings\n"));
  EXPECT_THAT(timeline, HasSubstr("\n10.0,0.3975,0.0000,1,1,4\n")) << timeline;
  EXPECT_EQ(Rubictl("timeline --classroom room --activity Painting", &out), 1);
  EXPECT_THAT(out, HasSubstr("Painting")) << out;
}

}  // namespace
}  // namespace rubi
