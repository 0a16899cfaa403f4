// End to end: rubi-sim writes a simulated world, a real rubid serves it, and
// rubictl (and the rubi_client library) drive episodes against it.
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_split.h"
#include "client/rubi_client.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/server/rubid_test_util.h"

namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

using rubi::testing::CommandResult;
using rubi::testing::RunCommand;

// One simulated world and one rubid for the whole binary.
class RubictlTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = fs::temp_directory_path() / ("rubictl_test_" + std::to_string(getpid()));
    fs::create_directories(dir_);
    // rubi-sim lives in <build>/models/, rubid in <build>/server/.
    const fs::path sim = fs::path(RUBID_PATH).parent_path().parent_path() / "models" / "rubi-sim";
    ASSERT_TRUE(fs::exists(sim)) << sim << " is missing: build the rubi-sim target";
    CommandResult gen =
        RunCommand(sim.string() + " --out-model " + (dir_ / "model").string() + " --out-tracks " +
                   (dir_ / "tracks.csv").string() + " --objects 12 --seed 3 --name e2e");
    ASSERT_EQ(gen.exit_code, 0) << gen.output;

    const std::string port_file = (dir_ / "port").string();
    const std::string model_dir = (dir_ / "model").string();
    pid_ = fork();
    if (pid_ == 0) {
      prctl(PR_SET_PDEATHSIG, SIGKILL);
      execl(RUBID_PATH, RUBID_PATH, "--listen", "127.0.0.1:0", "--port-file", port_file.c_str(),
            "--metrics-listen", "", "--model-dir", model_dir.c_str(), "--log-level", "warn",
            "--store", ":memory:", static_cast<char*>(nullptr));
      _exit(127);
    }
    for (int i = 0; i < 200 && port_ == 0; ++i) {
      std::ifstream in(port_file);
      if (!(in >> port_)) port_ = 0;
      if (port_ == 0) std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    ASSERT_GT(port_, 0) << "rubid wrote no port file";
  }

  static void TearDownTestSuite() {
    if (pid_ > 0) {
      kill(pid_, SIGTERM);
      int status = 0;
      waitpid(pid_, &status, 0);
      EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << "rubid exit status " << status;
    }
    fs::remove_all(dir_);
  }

  static std::string Target() { return "127.0.0.1:" + std::to_string(port_); }
  static std::string Ctl(const std::string& args) {
    return std::string(RUBICTL_PATH) + " --target " + Target() + " " + args;
  }
  static std::string Tracks() { return (dir_ / "tracks.csv").string(); }

  static fs::path dir_;
  static pid_t pid_;
  static int port_;
};

fs::path RubictlTest::dir_;
pid_t RubictlTest::pid_ = -1;
int RubictlTest::port_ = 0;

TEST_F(RubictlTest, HealthSaysServing) {
  CommandResult r = RunCommand(Ctl("health"));
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(r.output, "SERVING\n");
}

TEST_F(RubictlTest, ModelsListsTheSimulatedModel) {
  CommandResult r = RunCommand(Ctl("models"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("model e2e"));
  EXPECT_THAT(r.output, HasSubstr("simulated"));
  EXPECT_THAT(r.output, HasSubstr("labels (12): teddy_bear, giraffe"));
  EXPECT_THAT(r.output, HasSubstr("policies: random, sequential, infogain"));
}

// Parses "name v0 v1 ... ms" rows of the accuracy table.
std::vector<double> TableRow(const std::string& output, const std::string& policy) {
  for (absl::string_view line : absl::StrSplit(output, '\n')) {
    std::vector<std::string> cols = absl::StrSplit(line, ' ', absl::SkipWhitespace());
    if (cols.empty() || cols[0] != policy) continue;
    std::vector<double> v;
    for (size_t i = 1; i < cols.size(); ++i) v.push_back(std::stod(cols[i]));
    return v;
  }
  return {};
}

TEST_F(RubictlTest, RunPrintsAccuracyRowsPerPolicy) {
  const std::string csv = (dir_ / "acc.csv").string();
  for (const char* mode : {"", "--stream"}) {
    CommandResult r =
        RunCommand(Ctl("run --model e2e --tracks " + Tracks() +
                       " --policy random,infogain --episodes 60 --max-steps 4 --seed 5 --csv " +
                       csv + " " + mode));
    ASSERT_EQ(r.exit_code, 0) << r.output;
    EXPECT_THAT(r.output, HasSubstr("60 episodes per policy"));
    for (const char* policy : {"random", "infogain"}) {
      std::vector<double> row = TableRow(r.output, policy);
      ASSERT_EQ(row.size(), 5u) << r.output;  // 4 accuracies + ms/episode
      for (int a = 0; a < 4; ++a) {
        EXPECT_GE(row[a], 0.0);
        EXPECT_LE(row[a], 1.0);
        // Multiples of 1/60: the numbers are counts over the episodes.
        EXPECT_NEAR(row[a] * 60, std::round(row[a] * 60), 0.06);
      }
      EXPECT_GT(row[4], 0.0);
    }
    // Same starts for both policies: before any action they agree exactly.
    EXPECT_EQ(TableRow(r.output, "random")[0], TableRow(r.output, "infogain")[0]);
    // Fusing views helps (naive Bayes over 4 views vs 1) on this world.
    EXPECT_GT(TableRow(r.output, "infogain")[3], TableRow(r.output, "infogain")[0]);
  }
  std::ifstream in(csv);
  std::stringstream text;
  text << in.rdbuf();
  EXPECT_THAT(text.str(), HasSubstr("policy,actions,accuracy,episodes,mean_episode_ms\n"));
  EXPECT_THAT(text.str(), HasSubstr("\ninfogain,3,"));
}

TEST_F(RubictlTest, EpisodePrintsStepsAndFinalLabel) {
  CommandResult r = RunCommand(Ctl("episode --model e2e --policy sequential --tracks " + Tracks() +
                                   " --track test-giraffe-left-0 --max-steps 3"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("true label giraffe, left arm"));
  EXPECT_THAT(r.output, HasSubstr("step 1 "));
  EXPECT_THAT(r.output, HasSubstr("step 3 "));
  EXPECT_THAT(r.output, HasSubstr("next action"));
  EXPECT_THAT(r.output, HasSubstr("done (DONE_REASON_BUDGET)"));
  EXPECT_THAT(r.output, HasSubstr("final label "));
}

TEST_F(RubictlTest, ErrorsExitNonZeroWithTheDaemonsMessage) {
  CommandResult r = RunCommand(Ctl("run --model nope --tracks " + Tracks()));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.output, HasSubstr("NOT_FOUND"));
  r = RunCommand(Ctl("episode --model e2e --tracks " + Tracks() + " --track no-such-track"));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.output, HasSubstr("has no track 'no-such-track'"));
  r = RunCommand(std::string(RUBICTL_PATH) + " --target 127.0.0.1:1 --timeout 0.5 health");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.output, HasSubstr("UNAVAILABLE"));
}

TEST_F(RubictlTest, ClientLibraryMapsStatusesAndStreams) {
  rubi::client::ClientOptions opt;
  opt.target = Target();
  rubi::client::RubiClient client(opt);
  auto health = client.Health();
  ASSERT_TRUE(health.ok()) << health.status();
  EXPECT_EQ(*health, rubi::client::HealthStatus::kServing);

  rubi::v1::ObserveRequest bad;
  bad.set_episode_id("0123");
  EXPECT_EQ(client.Observe(bad).status().code(), absl::StatusCode::kInvalidArgument);
  bad.set_episode_id("ep_0123456789abcdef0123456789abcdef");  // well-formed, never issued
  bad.set_wrist_angle(1.0);
  for (int i = 0; i < 12; ++i) bad.mutable_belief()->add_probabilities(1.0f);
  auto observed = client.Observe(bad);
  EXPECT_EQ(observed.status().code(), absl::StatusCode::kNotFound) << observed.status();
  EXPECT_FALSE(observed.status().message().empty());

  rubi::v1::StartEpisodeRequest start;
  start.set_model("e2e");
  start.set_policy("random");
  start.set_arm(rubi::v1::ARM_LEFT);
  start.set_max_steps(2);
  auto stream = client.OpenEpisodeStream();
  ASSERT_TRUE(stream.ok());
  auto started = (*stream)->Start(start);
  ASSERT_TRUE(started.ok()) << started.status();
  EXPECT_EQ(started->num_labels(), 12u);
  rubi::v1::ObserveRequest obs;
  obs.set_wrist_angle(1.0);
  for (int i = 0; i < 11; ++i) obs.mutable_belief()->add_probabilities(0.0f);
  // 11 entries for 12 labels: answered with a stream error, stream stays open.
  auto wrong = (*stream)->Observe(obs);
  EXPECT_EQ(wrong.status().code(), absl::StatusCode::kInvalidArgument);
  obs.mutable_belief()->mutable_probabilities()->Add(1.0f);
  auto ok = (*stream)->Observe(obs);
  ASSERT_TRUE(ok.ok()) << ok.status();
  EXPECT_EQ(ok->step(), 1u);
  EXPECT_EQ(ok->predicted_label(), "zebra");  // the one-hot's label (index 11)
  auto ended = (*stream)->End();
  ASSERT_TRUE(ended.ok()) << ended.status();
  EXPECT_EQ(ended->summary().steps(), 1u);
}

}  // namespace
