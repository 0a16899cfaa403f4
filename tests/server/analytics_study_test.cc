// The scripted study end to end (issue 4 item 4): `rubi-robot-sim
// make-study` writes a Yale-faces classroom session whose truth fixes who
// seeks / avoids whom and which activities make the children smile; a real
// rubid (face pipeline on, file store) ingests the replay; the Analytics
// service must recover the scripted structure.
//
// Bounds, from the script's design (client/robot_sim/study.h):
// - a seek pair always attends together, with P(x) ~ 1/2, so P(x,y) - P(x)P(y)
//   ~ +1/4; an avoid pair never attends together, so ~ -1/4. We assert the
//   sign only: a few misidentified faces shift the values by ~1/24 each.
// - the smile probability of an activity is linear in its preference rank
//   (0.1 ... 0.9 over 8 activities); the expected share of joyful faces is
//   a + b * smile (a = normal photos read as joy, b = happy photos read as
//   joy minus a), also linear in rank, so the expected r is 1. Sampling
//   noise with ~24 faces per activity (3 trials x ~4 attendees x 2 frames)
//   is ~0.1 on shares that spread ~0.27 (sd of the ranks' smile values), an
//   expected r of ~0.94; 0.8 leaves room and still means p < 0.02 with 6
//   degrees of freedom.
// Skipped without ../shared (Yale faces) or the face-api weights.
#include <cstdlib>
#include <fstream>
#include <map>
#include <string>

#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "rubi/v1/analytics.grpc.pb.h"
#include "tests/server/rubid_test_util.h"

namespace rubi {
namespace {

namespace fs = std::filesystem;

fs::path RepoRoot() { return fs::path(__FILE__).parent_path().parent_path().parent_path(); }
fs::path RobotSim() {
  return fs::path(RUBID_PATH).parent_path().parent_path() / "client/robot_sim/rubi-robot-sim";
}

TEST(AnalyticsStudyTest, RecoversScriptedPairsAndPreference) {
  const fs::path shared(RUBI_SHARED_DIR);
  if (!fs::exists(shared / "data/faces/yale")) {
    GTEST_SKIP() << "no Yale faces under " << shared << "/data/faces/yale";
  }
  const fs::path faceapi = RepoRoot() / "var/models/face-api";
  if (!fs::exists(faceapi / "face_landmark_68_model-weights_manifest.json")) {
    GTEST_SKIP() << "face-api weights missing under " << faceapi
                 << "; run scripts/fetch-face-models.sh";
  }
  ASSERT_TRUE(fs::exists(RobotSim())) << RobotSim() << " not built";

  testing::RubidProcess rubid;
  const fs::path study = rubid.dir() / "study";
  const std::string make = RobotSim().string() + " make-study --shared " + shared.string() +
                           " --out " + study.string() +
                           " --seed 7 --children 8 --trials 3 --frames-per-child 2 > " +
                           (rubid.dir() / "make.txt").string() + " 2>&1";
  ASSERT_EQ(std::system(make.c_str()), 0) << make;

  rubid.Start({"--model-dir", testing::WriteTestModel(rubid.dir()).string(), "--store",
               (rubid.dir() / "rubi.db").string(), "--faces", "true", "--faceapi-dir",
               faceapi.string(), "--face-detector", "ssd", "--max-clock-skew", "100000000",
               "--log-level", "warn"});
  ASSERT_GT(rubid.port(), 0);
  const std::string target = "127.0.0.1:" + std::to_string(rubid.port());
  const fs::path run_log = rubid.dir() / "run.txt";
  const std::string run = RobotSim().string() + " --target " + target + " run --script " +
                          (study / "session.yaml").string() + " --speed 0 > " + run_log.string() +
                          " 2>&1";
  ASSERT_EQ(std::system(run.c_str()), 0) << [&] {
    std::ifstream in(run_log);
    return std::string(std::istreambuf_iterator<char>(in), {});
  }();

  nlohmann::json truth = nlohmann::json::parse(std::ifstream(study / "truth.json"));
  const std::string room = truth["classroom"];
  auto channel = grpc::CreateChannel(target, grpc::InsecureChannelCredentials());
  auto analytics = v1::Analytics::NewStub(channel);

  v1::GetRubiGramRequest rg_req;
  rg_req.set_classroom_id(room);
  v1::RubiGram gram;
  {
    grpc::ClientContext ctx;
    testing::SetDeadline(&ctx, 30);
    grpc::Status s = analytics->GetRubiGram(&ctx, rg_req, &gram);
    ASSERT_TRUE(s.ok()) << s.error_message();
  }
  EXPECT_EQ(gram.total_intervals(), 24u);  // 8 activities x 3 trials
  std::map<std::string, std::string> id_of;
  for (const auto& n : gram.nodes()) id_of[n.name()] = n.person_id();
  auto corrected = [&](const std::string& a, const std::string& b) -> std::optional<double> {
    if (!id_of.count(a) || !id_of.count(b)) return std::nullopt;
    std::string x = id_of[a], y = id_of[b];
    for (const auto& e : gram.edges()) {
      if ((e.person_id_a() == x && e.person_id_b() == y) ||
          (e.person_id_a() == y && e.person_id_b() == x)) {
        return e.chance_corrected();
      }
    }
    return std::nullopt;
  };
  for (const auto& pair : truth["seek"]) {
    auto v = corrected(pair[0], pair[1]);
    ASSERT_TRUE(v.has_value()) << "no edge for seek pair " << pair.dump();
    EXPECT_GT(*v, 0.0) << "seek pair " << pair.dump();
  }
  for (const auto& pair : truth["avoid"]) {
    auto v = corrected(pair[0], pair[1]);
    ASSERT_TRUE(v.has_value()) << "no edge for avoid pair " << pair.dump();
    EXPECT_LT(*v, 0.0) << "avoid pair " << pair.dump();
  }

  // One judge whose ranking is the scripted preference (1 = least liked).
  v1::CompareWithRatingsRequest cmp;
  cmp.set_classroom_id(room);
  cmp.set_score(v1::PREFERENCE_SCORE_NORMALIZED);
  auto* judge = cmp.add_judges();
  judge->set_judge("script");
  int rank = 1;
  for (const auto& name : truth["preference"]) (*judge->mutable_ranks())[name] = rank++;
  v1::RatingsComparison out;
  {
    grpc::ClientContext ctx;
    testing::SetDeadline(&ctx, 30);
    grpc::Status s = analytics->CompareWithRatings(&ctx, cmp, &out);
    ASSERT_TRUE(s.ok()) << s.error_message();
  }
  const v1::ChannelAgreement* joy = nullptr;
  for (const auto& c : out.channels()) {
    if (c.channel() == v1::EXPRESSION_CHANNEL_JOY) joy = &c;
  }
  ASSERT_NE(joy, nullptr);
  ASSERT_TRUE(joy->vs_mean().defined());
  EXPECT_EQ(joy->vs_mean().n(), 8u);
  EXPECT_GT(joy->vs_mean().r(), 0.8);
  EXPECT_LT(joy->vs_mean().p_two_tailed(), 0.02);

  // The preference ranking itself: the most liked activity by joy share is
  // in the script's top three.
  v1::GetActivityPreferencesRequest pr;
  pr.set_classroom_id(room);
  v1::ActivityPreferences prefs;
  {
    grpc::ClientContext ctx;
    testing::SetDeadline(&ctx, 30);
    grpc::Status s = analytics->GetActivityPreferences(&ctx, pr, &prefs);
    ASSERT_TRUE(s.ok()) << s.error_message();
  }
  ASSERT_EQ(prefs.activities_size(), 8);
  const auto& pref = truth["preference"];
  const std::string top = prefs.activities(0).name();
  EXPECT_TRUE(top == pref[7] || top == pref[6] || top == pref[5]) << top;
  std::cout << "joy r = " << joy->vs_mean().r() << " (p = " << joy->vs_mean().p_two_tailed()
            << "), top by joy: " << top << "\n";
}

}  // namespace
}  // namespace rubi
