// rubictl: command-line client for rubid.
//
//   rubictl [--target HOST:PORT] [--timeout S] [--token-file F] [--tls-ca F ...] health
//   rubictl credential new --name N --role robot|teacher|admin [--out-token FILE]
//                          [--classroom C]... [--robot R]...
//   rubictl tls new-ca|new-server|new-client ...   (client/rubictl_tls.h)
//   rubictl models [--model M]
//   rubictl episode --model M --policy P --tracks FILE --track ID [...]
//   rubictl run --model M --tracks FILE --policy P1,P2 --episodes N --max-steps K [...]
//   rubictl run-images --model M --tracks DATASET [...]   (client/rubictl_aor_images.h)
//   rubictl analytics rubigram|preferences|compare|timeline ...  (client/rubictl_analytics.h)
//   rubictl unknown list|label ...  (client/rubictl_unknown.h)
//   rubictl admin purge-expired|purge-classroom|export-person|audit ...  (client/rubictl_admin.h)
//   rubictl enroll --classroom C --folder DIR [--role toddler|adult|teacher] [--crops]
//   rubictl analyze --classroom C IMAGE...
//
// `episode` and `run` simulate the robot GERMS-style from a belief-track file
// (docs/belief-tracks.md): the daemon chooses each action, and the next view
// is the track's frame nearest to the action's target angle. Every number
// `run` prints comes from the daemon's answers.
// --token-file sends the file's token as `authorization: Bearer <token>` on
// every call (rubid's credentials, docs/configuration.md). `credential new`
// talks to no daemon: it prints a credentials-file entry (the token's
// SHA-256) on stdout and writes the token to --out-token (mode 0600), or
// prints it on stderr's last line when no file is given. The --tls-* flags
// (client/tls_flags.h) make every call over TLS; `tls ...` talks to no daemon.
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cctype>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <functional>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "CLI/CLI.hpp"
#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "client/rubi_client.h"
#include "client/rubictl_admin.h"
#include "client/rubictl_analytics.h"
#include "client/rubictl_aor_images.h"
#include "client/rubictl_faces.h"
#include "client/rubictl_tls.h"
#include "client/rubictl_unknown.h"
#include "client/tls_flags.h"
#include "models/aor/tracks.h"
#include "server/credential.h"

namespace {

using rubi::aor::BeliefTrack;
using rubi::client::RubiClient;
namespace v1 = rubi::v1;

struct EpisodeArgs {
  std::string model, policy, tracks_file, update = "naive_bayes";
  int max_steps = 6;
  uint64_t seed = 1;
  bool stream = false;
};

// One episode over either the unary calls or one StreamEpisode stream.
class Driver {
 public:
  Driver(RubiClient* client, bool stream) : client_(client), use_stream_(stream) {}

  absl::StatusOr<v1::StartEpisodeResponse> Start(const v1::StartEpisodeRequest& req) {
    if (use_stream_) {
      auto s = client_->OpenEpisodeStream();
      if (!s.ok()) return s.status();
      stream_ = std::move(*s);
      return stream_->Start(req);
    }
    auto r = client_->StartEpisode(req);
    if (r.ok()) id_ = r->episode_id();
    return r;
  }
  absl::StatusOr<v1::ObserveResponse> Observe(v1::ObserveRequest req) {
    if (use_stream_) return stream_->Observe(req);
    req.set_episode_id(id_);
    return client_->Observe(req);
  }
  absl::StatusOr<v1::EndEpisodeResponse> End() {
    if (use_stream_) return stream_->End();
    return client_->EndEpisode(id_);
  }

 private:
  RubiClient* client_;
  bool use_stream_;
  std::string id_;
  std::unique_ptr<rubi::client::EpisodeStream> stream_;
};

absl::StatusOr<v1::BeliefUpdate> ParseUpdate(const std::string& name) {
  if (name == "naive_bayes") return v1::BELIEF_UPDATE_NAIVE_BAYES;
  if (name == "dirichlet") return v1::BELIEF_UPDATE_DIRICHLET;
  return absl::InvalidArgumentError(
      absl::StrCat("--update is '", name, "', expected naive_bayes or dirichlet"));
}

v1::Arm ToProtoArm(rubi::aor::Arm arm) {
  return arm == rubi::aor::Arm::kLeft ? v1::ARM_LEFT : v1::ARM_RIGHT;
}

absl::StatusOr<v1::ModelInfo> FetchModel(RubiClient& client, const std::string& model) {
  auto info = client.GetModelInfo(model);
  if (!info.ok()) return info.status();
  for (const v1::ModelInfo& m : info->models()) {
    if (m.name() == model) return m;
  }
  return absl::NotFoundError(absl::StrCat("the daemon serves no model named '", model, "'"));
}

absl::StatusOr<std::vector<BeliefTrack>> LoadTracks(const std::string& file,
                                                    const v1::ModelInfo& model) {
  std::vector<std::string> labels(model.labels().begin(), model.labels().end());
  auto tracks = rubi::aor::ReadBeliefTracks(file, labels);
  if (!tracks.ok()) return tracks.status();
  if (tracks->empty()) return absl::InvalidArgumentError(absl::StrCat(file, ": no tracks"));
  return tracks;
}

// Predicted label index after each observation (index = actions taken). An
// episode that stops early keeps its last prediction for the later columns.
struct EpisodeOutcome {
  std::vector<int> predicted;
  double seconds = 0;
};

using StepHook = std::function<void(const v1::ObserveResponse&, double angle)>;

absl::StatusOr<EpisodeOutcome> RunEpisode(RubiClient& client, const EpisodeArgs& args,
                                          v1::BeliefUpdate update, const BeliefTrack& track,
                                          v1::Arm arm, double start_angle, uint64_t seed,
                                          const StepHook& hook) {
  const auto t0 = std::chrono::steady_clock::now();
  Driver driver(&client, args.stream);
  v1::StartEpisodeRequest start;
  start.set_model(args.model);
  start.set_policy(args.policy);
  start.set_arm(arm);
  start.set_belief_update(update);
  start.set_max_steps(static_cast<uint32_t>(args.max_steps));
  start.set_seed(seed);
  auto started = driver.Start(start);
  if (!started.ok()) return started.status();
  EpisodeOutcome out;
  double angle = start_angle;
  for (int step = 1; step <= args.max_steps; ++step) {
    const rubi::aor::BeliefFrame& frame = track.Observe(angle);
    v1::ObserveRequest req;
    req.set_wrist_angle(frame.angle);
    req.set_step(static_cast<uint32_t>(step));
    req.set_top_k(3);
    req.mutable_belief()->mutable_probabilities()->Add(frame.belief.begin(), frame.belief.end());
    auto obs = driver.Observe(req);
    if (!obs.ok()) return obs.status();
    if (hook) hook(*obs, frame.angle);
    out.predicted.push_back(static_cast<int>(obs->predicted_label_index()));
    if (obs->done() || !obs->has_next_action()) break;
    angle = obs->next_action().target_angle();
  }
  while (static_cast<int>(out.predicted.size()) < args.max_steps) {
    out.predicted.push_back(out.predicted.back());
  }
  if (auto ended = driver.End(); !ended.ok()) return ended.status();
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

int Fail(const absl::Status& s) {
  std::fprintf(stderr, "rubictl: %s\n", s.ToString().c_str());
  return 1;
}

int CmdHealth(RubiClient& client) {
  auto h = client.Health();
  if (!h.ok()) return Fail(h.status());
  std::printf("%s\n", rubi::client::HealthStatusName(*h));
  return *h == rubi::client::HealthStatus::kServing ? 0 : 1;
}

int CmdModels(RubiClient& client, const std::string& model) {
  auto info = client.GetModelInfo(model);
  if (!info.ok()) return Fail(info.status());
  for (const v1::ModelInfo& m : info->models()) {
    std::printf("model %s\n  description: %s\n  provenance: %s\n  labels (%u): %s\n",
                m.name().c_str(), m.description().c_str(), m.provenance().c_str(), m.num_labels(),
                absl::StrJoin(m.labels(), ", ").c_str());
    std::printf("  actions (%s): %s\n", m.action_kind().c_str(),
                absl::StrJoin(m.action_values(), " ", [](std::string* o, double v) {
                  absl::StrAppend(o, absl::StrFormat("%+.4f", v));
                }).c_str());
    for (const v1::ArmRange& r : m.arms()) {
      std::printf("  arm %s: [%.4f, %.4f]\n", v1::Arm_Name(r.arm()).c_str(), r.min_angle(),
                  r.max_angle());
    }
    std::printf(
        "  policies: %s (default %s)\n  dirichlet: %s, observation model: %s, accepts images: "
        "%s\n",
        absl::StrJoin(m.policies(), ", ").c_str(), m.default_policy().c_str(),
        m.has_dirichlet() ? "yes" : "no", m.has_observation_model() ? "yes" : "no",
        m.accepts_images() ? "yes" : "no");
  }
  return 0;
}

int CmdEpisode(RubiClient& client, const EpisodeArgs& args, const std::string& track_id,
               const std::string& arm_name, double start_angle) {
  auto update = ParseUpdate(args.update);
  if (!update.ok()) return Fail(update.status());
  auto model = FetchModel(client, args.model);
  if (!model.ok()) return Fail(model.status());
  auto tracks = LoadTracks(args.tracks_file, *model);
  if (!tracks.ok()) return Fail(tracks.status());
  const BeliefTrack* track = nullptr;
  for (const BeliefTrack& t : *tracks) {
    if (t.id == track_id) track = &t;
  }
  if (track == nullptr) {
    return Fail(
        absl::NotFoundError(absl::StrCat(args.tracks_file, " has no track '", track_id, "'")));
  }
  v1::Arm arm = ToProtoArm(track->arm);
  if (arm_name == "left") arm = v1::ARM_LEFT;
  if (arm_name == "right") arm = v1::ARM_RIGHT;
  if (std::isnan(start_angle)) start_angle = track->frames[track->frames.size() / 2].angle;
  std::printf("track %s (true label %s, %s arm), policy %s, start angle %.4f\n", track->id.c_str(),
              model->labels(track->label).c_str(), rubi::aor::ArmName(track->arm),
              args.policy.c_str(), start_angle);
  auto out = RunEpisode(
      client, args, *update, *track, arm, start_angle, args.seed,
      [](const v1::ObserveResponse& r, double angle) {
        std::string top;
        for (const v1::LabelProbability& lp : r.top()) {
          absl::StrAppend(&top, absl::StrFormat("  %s %.3f", lp.label(), lp.probability()));
        }
        std::printf("step %u  angle %.4f  top:%s\n", r.step(), angle, top.c_str());
        if (r.has_next_action()) {
          std::printf("        next action %u: offset %+.4f -> target %.4f\n",
                      r.next_action().index(), r.next_action().offset(),
                      r.next_action().target_angle());
        } else {
          std::printf("        done (%s)\n", v1::DoneReason_Name(r.done_reason()).c_str());
        }
      });
  if (!out.ok()) return Fail(out.status());
  const int final_label = out->predicted.back();
  std::printf("final label %s (%s), %.2f ms\n", model->labels(final_label).c_str(),
              final_label == track->label ? "correct" : "wrong", out->seconds * 1e3);
  return 0;
}

int CmdRun(RubiClient& client, const EpisodeArgs& base, const std::string& policies_csv,
           int episodes, const std::string& csv_out) {
  auto update = ParseUpdate(base.update);
  if (!update.ok()) return Fail(update.status());
  auto model = FetchModel(client, base.model);
  if (!model.ok()) return Fail(model.status());
  auto tracks = LoadTracks(base.tracks_file, *model);
  if (!tracks.ok()) return Fail(tracks.status());
  std::vector<std::string> policies = absl::StrSplit(policies_csv, ',', absl::SkipEmpty());
  if (policies.empty()) return Fail(absl::InvalidArgumentError("--policy lists no policy"));

  // The same starts for every policy, so the comparison is paired.
  struct Start {
    size_t track, frame;
  };
  std::vector<Start> starts(episodes);
  std::mt19937_64 rng(base.seed);
  for (Start& s : starts) {
    s.track = std::uniform_int_distribution<size_t>(0, tracks->size() - 1)(rng);
    s.frame = std::uniform_int_distribution<size_t>(0, (*tracks)[s.track].frames.size() - 1)(rng);
  }
  const int k = base.max_steps;
  std::vector<std::vector<double>> accuracy(policies.size(), std::vector<double>(k, 0.0));
  std::vector<double> mean_ms(policies.size(), 0.0);
  for (size_t p = 0; p < policies.size(); ++p) {
    EpisodeArgs args = base;
    args.policy = policies[p];
    std::vector<int> correct(k, 0);
    double total_s = 0;
    for (int e = 0; e < episodes; ++e) {
      const BeliefTrack& t = (*tracks)[starts[e].track];
      auto out = RunEpisode(client, args, *update, t, ToProtoArm(t.arm),
                            t.frames[starts[e].frame].angle, base.seed * 1000003 + e, {});
      if (!out.ok()) {
        return Fail(absl::Status(
            out.status().code(),
            absl::StrCat("policy ", policies[p], ", episode ", e, ": ", out.status().message())));
      }
      for (int a = 0; a < k; ++a) correct[a] += out->predicted[a] == t.label;
      total_s += out->seconds;
    }
    for (int a = 0; a < k; ++a) accuracy[p][a] = static_cast<double>(correct[a]) / episodes;
    mean_ms[p] = total_s / episodes * 1e3;
  }

  std::printf("accuracy after N actions: model %s, %d episodes per policy, update %s, %s calls\n",
              base.model.c_str(), episodes, base.update.c_str(), base.stream ? "stream" : "unary");
  std::string header = absl::StrFormat("%-12s", "policy");
  for (int a = 0; a < k; ++a) absl::StrAppend(&header, absl::StrFormat(" %6d", a));
  absl::StrAppend(&header, "   ms/episode");
  std::printf("%s\n", header.c_str());
  for (size_t p = 0; p < policies.size(); ++p) {
    std::string row = absl::StrFormat("%-12s", policies[p]);
    for (int a = 0; a < k; ++a) absl::StrAppend(&row, absl::StrFormat(" %6.3f", accuracy[p][a]));
    absl::StrAppend(&row, absl::StrFormat("   %10.2f", mean_ms[p]));
    std::printf("%s\n", row.c_str());
  }
  if (!csv_out.empty()) {
    std::ofstream csv(csv_out);
    csv << "policy,actions,accuracy,episodes,mean_episode_ms\n";
    for (size_t p = 0; p < policies.size(); ++p) {
      for (int a = 0; a < k; ++a) {
        csv << absl::StrFormat("%s,%d,%.6f,%d,%.4f\n", policies[p], a, accuracy[p][a], episodes,
                               mean_ms[p]);
      }
    }
    if (!csv) return Fail(absl::PermissionDeniedError(absl::StrCat(csv_out, ": write failed")));
  }
  return 0;
}

// Names go into YAML and log lines unquoted by readers, so keep them plain.
bool ValidCredentialName(const std::string& name) {
  if (name.empty() || name.size() > 64) return false;
  for (char c : name) {
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_' || c == '.')) {
      return false;
    }
  }
  return true;
}

int CmdCredentialNew(const std::string& name, const std::string& role_name,
                     const std::string& out_token, const std::vector<std::string>& classrooms,
                     const std::vector<std::string>& robots) {
  if (!ValidCredentialName(name)) {
    return Fail(absl::InvalidArgumentError(absl::StrFormat(
        "--name '%s' must be 1-64 characters of letters, digits, '-', '_' or '.'", name)));
  }
  auto role = rubi::server::ParseRole(role_name);
  if (!role.ok()) return Fail(role.status());
  for (const auto& [ids, flag] :
       {std::pair{&classrooms, "--classroom"}, std::pair{&robots, "--robot"}}) {
    for (const std::string& id : *ids) {
      if (!ValidCredentialName(id)) {
        return Fail(absl::InvalidArgumentError(absl::StrFormat(
            "%s '%s' must be 1-64 characters of letters, digits, '-', '_' or '.'", flag, id)));
      }
    }
  }
  if (*role == rubi::server::Role::kAdmin && (!classrooms.empty() || !robots.empty())) {
    return Fail(absl::InvalidArgumentError(
        "an admin acts on every classroom: drop --classroom / --robot, or use --role teacher"));
  }
  if (*role == rubi::server::Role::kTeacher && !robots.empty()) {
    return Fail(absl::InvalidArgumentError("--robot applies to robot credentials only"));
  }
  if (*role != rubi::server::Role::kAdmin && classrooms.empty()) {
    std::fprintf(stderr,
                 "warning: no --classroom: this %s may act in every classroom "
                 "(docs/security.md)\n",
                 role_name.c_str());
  }
  auto token = rubi::server::NewToken();
  if (!token.ok()) return Fail(token.status());
  if (!out_token.empty()) {
    // O_EXCL: never overwrite (or follow a link to) an existing file.
    int fd = open(out_token.c_str(), O_WRONLY | O_CREAT | O_EXCL, 0600);
    if (fd < 0) {
      return Fail(absl::FailedPreconditionError(
          absl::StrFormat("cannot create --out-token %s (%s); it must not exist yet", out_token,
                          std::strerror(errno))));
    }
    const std::string line = *token + "\n";
    const bool written = write(fd, line.data(), line.size()) == static_cast<ssize_t>(line.size());
    if (close(fd) != 0 || !written) {
      return Fail(absl::UnavailableError(absl::StrCat("cannot write --out-token ", out_token)));
    }
  }
  std::printf("%s", rubi::server::CredentialEntryYaml(name, *role, rubi::server::HashToken(*token),
                                                      classrooms, robots)
                        .c_str());
  if (out_token.empty()) {
    std::fprintf(stderr, "token (give it to the client; it is not stored anywhere):\n%s\n",
                 token->c_str());
  } else {
    std::fprintf(stderr, "token written to %s (mode 0600)\n", out_token.c_str());
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Command-line client for rubid (rubi.v1.ActiveRecognition, Perception, People)"};
  app.require_subcommand(1);
  rubi::client::ClientOptions options;
  double timeout_s = 5.0;
  app.add_option("--target", options.target, "Daemon address HOST:PORT")->capture_default_str();
  app.add_option("--timeout", timeout_s, "Deadline of each call, seconds")
      ->check(CLI::Range(0.001, 3600.0))
      ->capture_default_str();
  std::string token_file;
  app.add_option("--token-file", token_file,
                 "File holding a credential's token, sent as 'authorization: Bearer <token>'");
  rubi::client::TlsFlags tls_flags;
  rubi::client::AddTlsFlags(&app, &tls_flags);
  rubi::client::TlsCommandArgs tls_args;
  rubi::client::AddTlsCommand(app, &tls_args);

  std::string cred_name, cred_role, cred_out;
  std::vector<std::string> cred_classrooms, cred_robots;
  CLI::App* credential = app.add_subcommand("credential", "Make credentials for rubid");
  credential->require_subcommand(1);
  CLI::App* cred_new =
      credential->add_subcommand("new", "Print a credentials-file entry for a new random token");
  cred_new->add_option("--name", cred_name, "Credential name (logged on denials)")->required();
  cred_new->add_option("--role", cred_role, "robot|teacher|admin")
      ->required()
      ->check(CLI::IsMember({"robot", "teacher", "admin"}));
  cred_new->add_option("--out-token", cred_out, "Write the token here (mode 0600, new file)");
  cred_new->add_option("--classroom", cred_classrooms,
                       "A classroom this credential may act in (repeat; none = all)");
  cred_new->add_option("--robot", cred_robots,
                       "Robot credentials: a robot id it may act as (repeat; none = all)");

  CLI::App* health = app.add_subcommand("health", "grpc.health.v1 check of the daemon");
  std::string models_filter;
  CLI::App* models = app.add_subcommand("models", "Print the models the daemon serves");
  models->add_option("--model", models_filter, "Only this model");

  EpisodeArgs ep;
  std::string track_id, arm_name;
  double start_angle = std::nan("");
  CLI::App* episode = app.add_subcommand("episode", "Drive one episode from a belief track");
  episode->add_option("--model", ep.model, "Object model name")->required();
  episode->add_option("--policy", ep.policy, "Policy (empty: the model's default)");
  episode->add_option("--tracks", ep.tracks_file, "Belief-track CSV")->required();
  episode->add_option("--track", track_id, "Track id in the file")->required();
  episode->add_option("--arm", arm_name, "Override the track's arm")
      ->check(CLI::IsMember({"left", "right"}));
  episode->add_option("--start-angle", start_angle, "First view's angle (default: mid-track)");
  episode->add_option("--update", ep.update, "naive_bayes or dirichlet")->capture_default_str();
  episode->add_option("--max-steps", ep.max_steps, "Observations")
      ->check(CLI::Range(1, 1000))
      ->capture_default_str();
  episode->add_option("--seed", ep.seed, "Policy seed")->capture_default_str();
  episode->add_flag("--stream", ep.stream, "Use StreamEpisode instead of unary calls");

  EpisodeArgs run;
  std::string policies = "random,sequential,infogain", csv_out;
  int episodes = 100;
  CLI::App* run_cmd = app.add_subcommand(
      "run", "Accuracy after 0..K-1 actions per policy over random starts of the tracks");
  run_cmd->add_option("--model", run.model, "Object model name")->required();
  run_cmd->add_option("--tracks", run.tracks_file, "Belief-track CSV (test tracks)")->required();
  run_cmd->add_option("--policy", policies, "Comma-separated policies")->capture_default_str();
  run_cmd->add_option("--episodes", episodes, "Episodes per policy")
      ->check(CLI::Range(1, 10000000))
      ->capture_default_str();
  run_cmd->add_option("--max-steps", run.max_steps, "Observations per episode (K)")
      ->check(CLI::Range(1, 1000))
      ->capture_default_str();
  run_cmd->add_option("--seed", run.seed, "Seed of the starts and policies")->capture_default_str();
  run_cmd->add_option("--update", run.update, "naive_bayes or dirichlet")->capture_default_str();
  run_cmd->add_flag("--stream", run.stream, "Use StreamEpisode instead of unary calls");
  run_cmd->add_option("--csv", csv_out, "Also write the table as CSV");

  rubi::client::RunImagesArgs run_images;
  CLI::App* run_images_cmd = rubi::client::AddRunImagesCommand(app, &run_images);

  std::string enroll_classroom, enroll_folder, enroll_role = "toddler";
  bool enroll_crops = false;
  CLI::App* enroll = app.add_subcommand(
      "enroll", "Enrol people from a folder with one sub-folder of images per person");
  enroll->add_option("--classroom", enroll_classroom, "Classroom id")->required();
  enroll->add_option("--folder", enroll_folder, "Folder of per-person sub-folders")->required();
  enroll->add_option("--role", enroll_role, "toddler|adult|teacher")
      ->check(CLI::IsMember({"toddler", "adult", "teacher"}))
      ->capture_default_str();
  enroll->add_flag("--crops", enroll_crops, "The images are tight face crops (skip detection)");

  std::string analyze_classroom;
  std::vector<std::string> analyze_images;
  CLI::App* analyze = app.add_subcommand("analyze", "Analyse images and print their faces");
  analyze->add_option("--classroom", analyze_classroom, "Classroom id")->required();
  analyze->add_option("images", analyze_images, "Image files")->required();

  rubi::client::AnalyticsArgs analytics_args;
  CLI::App* analytics_cmd = rubi::client::AddAnalyticsCommand(app, &analytics_args);
  rubi::client::UnknownArgs unknown_args;
  CLI::App* unknown_cmd = rubi::client::AddUnknownCommand(app, &unknown_args);
  rubi::client::AdminArgs admin_args;
  CLI::App* admin_cmd = rubi::client::AddAdminCommand(app, &admin_args);

  CLI11_PARSE(app, argc, argv);
  if (cred_new->parsed())
    return CmdCredentialNew(cred_name, cred_role, cred_out, cred_classrooms, cred_robots);
  if (tls_args.new_ca->parsed() || tls_args.new_server->parsed() || tls_args.new_client->parsed()) {
    return rubi::client::CmdTls(tls_args);
  }
  auto tls = rubi::client::LoadTlsOptions(tls_flags);
  if (!tls.ok()) return Fail(tls.status());
  options.tls = *std::move(tls);
  if (!token_file.empty()) {
    auto token = rubi::client::ReadTokenFile(token_file);
    if (!token.ok()) return Fail(token.status());
    options.token = *token;
  }
  options.timeout = std::chrono::milliseconds(static_cast<int64_t>(timeout_s * 1000));
  RubiClient client(options);
  if (health->parsed()) return CmdHealth(client);
  if (models->parsed()) return CmdModels(client, models_filter);
  if (episode->parsed()) return CmdEpisode(client, ep, track_id, arm_name, start_angle);
  if (run_cmd->parsed()) return CmdRun(client, run, policies, episodes, csv_out);
  if (run_images_cmd->parsed()) return rubi::client::CmdRunImages(client, run_images);
  if (analytics_cmd->parsed()) return rubi::client::CmdAnalytics(client, analytics_args);
  if (unknown_cmd->parsed()) return rubi::client::CmdUnknown(client, unknown_args);
  if (admin_cmd->parsed()) return rubi::client::CmdAdmin(client, admin_args);
  if (enroll->parsed()) {
    return rubi::client::CmdEnroll(client, enroll_classroom, enroll_folder, enroll_role,
                                   enroll_crops);
  }
  if (analyze->parsed()) return rubi::client::CmdAnalyze(client, analyze_classroom, analyze_images);
  return 2;
}
