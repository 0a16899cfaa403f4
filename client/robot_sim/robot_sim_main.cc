// rubi-robot-sim: plays a robot in a classroom session against rubid.
//
//   rubi-robot-sim run --script S.yaml [--target A] [--speed X] [--start T] [--tag-activity]
//                      [--stream-per-activity] [--enroll-only]
//   rubi-robot-sim demo [--demo-dir var/models/face-api-demo] [--target A] [--speed X]
//   rubi-robot-sim make-study --shared DIR --out DIR [--seed N] [--children N] ...
//
// `run` enrols the script's people (skipping names already enrolled in the
// classroom), then replays its activities through Classroom.StartActivity /
// EndActivity and its frames through one Perception.StreamFrames stream
// (drop policy WAIT, so the daemon analyses every frame), or one stream per
// activity with --stream-per-activity (behind a load balancer the streams
// spread over the replicas); --enroll-only stops after the enrolment. Script times are
// seconds from the session start; capture times are start + script time.
// --speed X replays X times faster (0: no waiting). --start defaults to now
// for real time and to now - duration when accelerated, so capture times are
// never in the daemon's future (accelerated replays of sessions longer than
// rubid's faces.max_clock_skew_seconds need that raised).
// `demo` enrols the people of the face-api demo photos (a crop per detected
// face, up to 4 per photo) and replays MakeDemoScript. Exit code 0 only
// when every call and every frame succeeded.
// --token-file sends a credential's token on every call; enrolment uses
// rubi.v1.People (teacher-facing) and the replay Classroom/Perception
// (robot-facing), so a run that enrols needs an admin credential.
// --tls-ca/--tls-cert/--tls-key/--tls-server-name (client/tls_flags.h) dial
// rubid over TLS.
#include <atomic>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <map>
#include <thread>

#include "CLI/CLI.hpp"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "client/robot_sim/session_script.h"
#include "client/robot_sim/study.h"
#include "client/rubi_client.h"
#include "client/tls_flags.h"
#include "grpcpp/grpcpp.h"
#include "opencv2/imgcodecs.hpp"
#include "rubi/v1/classroom.grpc.pb.h"
#include "rubi/v1/people.grpc.pb.h"
#include "rubi/v1/perception.grpc.pb.h"

namespace {

namespace fs = std::filesystem;
namespace v1 = rubi::v1;
using rubi::robot_sim::SessionScript;

struct Rpc {
  std::shared_ptr<grpc::Channel> channel;
  std::unique_ptr<v1::Classroom::Stub> classroom;
  std::unique_ptr<v1::Perception::Stub> perception;
  std::unique_ptr<v1::People::Stub> people;
  void Deadline(grpc::ClientContext* ctx, int seconds = 30) const {
    ctx->set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(seconds));
  }
};

Rpc Connect(const std::string& target, const std::string& token,
            const rubi::client::TlsOptions& tls) {
  grpc::ChannelArguments args;
  args.SetMaxSendMessageSize(32 << 20);
  args.SetMaxReceiveMessageSize(32 << 20);
  Rpc r;
  r.channel = rubi::client::MakeChannel(target, args, token, tls);
  r.classroom = v1::Classroom::NewStub(r.channel);
  r.perception = v1::Perception::NewStub(r.channel);
  r.people = v1::People::NewStub(r.channel);
  return r;
}

bool ReadFile(const std::string& path, std::string* out) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return false;
  out->assign(std::istreambuf_iterator<char>(in), {});
  return true;
}

void SetTime(absl::Time t, google::protobuf::Timestamp* ts) {
  const int64_t s = absl::ToUnixSeconds(t);
  ts->set_seconds(s);
  ts->set_nanos(static_cast<int32_t>(absl::ToInt64Nanoseconds(t - absl::FromUnixSeconds(s))));
}

v1::ActivityKind Kind(const std::string& k) {
  if (k == "song") return v1::ACTIVITY_KIND_SONG;
  if (k == "game") return v1::ACTIVITY_KIND_GAME;
  if (k == "give_and_take") return v1::ACTIVITY_KIND_GIVE_AND_TAKE;
  return v1::ACTIVITY_KIND_IDLE;
}

int Fail(const std::string& what, const grpc::Status& s) {
  std::fprintf(stderr, "rubi-robot-sim: %s: %s (code %d)\n", what.c_str(),
               s.error_message().c_str(), static_cast<int>(s.error_code()));
  return 1;
}

int Enroll(const Rpc& rpc, const SessionScript& script) {
  if (script.enroll.empty()) return 0;
  std::map<std::string, std::string> existing;
  {
    grpc::ClientContext ctx;
    rpc.Deadline(&ctx);
    v1::ListPeopleRequest req;
    req.set_classroom_id(script.classroom);
    v1::ListPeopleResponse resp;
    grpc::Status s = rpc.people->ListPeople(&ctx, req, &resp);
    if (!s.ok()) return Fail("ListPeople", s);
    for (const auto& p : resp.people()) existing[p.name()] = p.person_id();
  }
  for (const auto& person : script.enroll) {
    if (existing.count(person.name)) continue;
    v1::EnrollPersonRequest req;
    req.set_classroom_id(script.classroom);
    req.set_name(person.name);
    req.set_role(v1::ROLE_TODDLER);
    for (const auto& path : person.images) {
      auto* img = req.add_images();
      img->set_is_face_crop(person.crops);
      if (!ReadFile(path, img->mutable_image()->mutable_encoded())) {
        std::fprintf(stderr, "rubi-robot-sim: cannot read %s\n", path.c_str());
        return 1;
      }
    }
    grpc::ClientContext ctx;
    rpc.Deadline(&ctx, 120);
    v1::Person resp;
    grpc::Status s = rpc.people->EnrollPerson(&ctx, req, &resp);
    if (!s.ok()) return Fail("EnrollPerson " + person.name, s);
    std::printf("enrolled %s as %s\n", person.name.c_str(), resp.person_id().c_str());
  }
  return 0;
}

struct ReplayOptions {
  double speed = 1.0;
  std::string start;  // RFC 3339, "now", or empty (auto)
  bool tag_activity = false;
  bool stream_per_activity = false;
};

int Replay(const Rpc& rpc, const SessionScript& script, const ReplayOptions& o) {
  absl::Time start = absl::Now();
  if (!o.start.empty() && o.start != "now") {
    std::string err;
    if (!absl::ParseTime(absl::RFC3339_full, o.start, &start, &err)) {
      std::fprintf(stderr, "rubi-robot-sim: --start '%s' is not RFC 3339: %s\n", o.start.c_str(),
                   err.c_str());
      return 2;
    }
  } else if (o.start.empty() && o.speed != 1.0) {
    start -= absl::Seconds(script.duration());
  }
  const auto wall0 = std::chrono::steady_clock::now();
  auto wait_until = [&](double t) {
    if (o.speed <= 0) return;
    std::this_thread::sleep_until(wall0 + std::chrono::duration<double>(t / o.speed));
  };

  // One StreamFrames stream for the session, or one per activity
  // (--stream-per-activity: behind a load balancer each stream may go to
  // another replica, so one robot's work spreads over them).
  std::atomic<size_t> frames_ok{0}, frames_bad{0}, faces{0}, known{0};
  struct FrameStream {
    grpc::ClientContext ctx;
    std::unique_ptr<grpc::ClientReaderWriter<v1::Frame, v1::FrameAnalysis>> rw;
    std::thread reader;
  };
  std::unique_ptr<FrameStream> stream;
  auto open_stream = [&] {
    auto fs = std::make_unique<FrameStream>();
    fs->ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::hours(24));
    fs->rw = rpc.perception->StreamFrames(&fs->ctx);
    auto* rw = fs->rw.get();
    fs->reader = std::thread([&, rw] {
      v1::FrameAnalysis a;
      while (rw->Read(&a)) {
        if (a.has_error() && a.error().code() != 0) {
          ++frames_bad;
          std::fprintf(stderr, "rubi-robot-sim: frame %llu: %s\n",
                       static_cast<unsigned long long>(a.sequence()), a.error().message().c_str());
          continue;
        }
        ++frames_ok;
        faces += a.faces_size();
        for (const auto& f : a.faces()) known += f.identity().known() ? 1 : 0;
      }
    });
    return fs;
  };
  // Half-closes, waits for the last answers; the stream's status.
  auto close_stream = [](std::unique_ptr<FrameStream> fs) {
    fs->rw->WritesDone();
    fs->reader.join();
    return fs->rw->Finish();
  };
  stream = open_stream();

  std::vector<std::string> ids(script.activities.size());
  uint64_t sequence = 0;
  int rc = 0;
  for (const auto& ev : rubi::robot_sim::BuildTimeline(script)) {
    wait_until(ev.time);
    const auto& act = script.activities[ev.activity];
    const absl::Time when = start + absl::Seconds(ev.time);
    if (ev.type == rubi::robot_sim::TimelineEvent::kStart) {
      if (o.stream_per_activity && sequence > 0) {
        grpc::Status s = close_stream(std::move(stream));
        if (!s.ok()) {
          rc = Fail("StreamFrames", s);
          break;
        }
        stream = open_stream();
      }
      v1::StartActivityRequest req;
      req.set_classroom_id(script.classroom);
      req.set_robot_id(script.robot);
      req.set_name(act.name);
      req.set_kind(Kind(act.kind));
      SetTime(when, req.mutable_start_time());
      grpc::ClientContext ctx;
      rpc.Deadline(&ctx);
      v1::StartActivityResponse resp;
      grpc::Status s = rpc.classroom->StartActivity(&ctx, req, &resp);
      if (!s.ok()) {
        rc = Fail("StartActivity " + act.name, s);
        break;
      }
      ids[ev.activity] = resp.activity_id();
      std::printf("%8.1f s  start %-16s %s\n", ev.time, act.name.c_str(),
                  resp.activity_id().c_str());
    } else if (ev.type == rubi::robot_sim::TimelineEvent::kEnd) {
      v1::EndActivityRequest req;
      req.set_activity_id(ids[ev.activity]);
      SetTime(when, req.mutable_end_time());
      grpc::ClientContext ctx;
      rpc.Deadline(&ctx);
      v1::EndActivityResponse resp;
      grpc::Status s = rpc.classroom->EndActivity(&ctx, req, &resp);
      if (!s.ok()) {
        rc = Fail("EndActivity " + act.name, s);
        break;
      }
    } else {
      const auto& f = act.frames[ev.frame];
      v1::Frame frame;
      if (!ReadFile(f.file, frame.mutable_image()->mutable_encoded())) {
        std::fprintf(stderr, "rubi-robot-sim: cannot read %s\n", f.file.c_str());
        rc = 1;
        break;
      }
      frame.set_camera_id(f.camera);
      SetTime(when, frame.mutable_capture_time());
      frame.set_robot_id(script.robot);
      frame.set_classroom_id(script.classroom);
      if (o.tag_activity) frame.set_activity_id(ids[ev.activity]);
      frame.set_sequence(++sequence);
      frame.set_drop_policy(v1::DROP_POLICY_WAIT);
      if (!stream->rw->Write(frame)) {
        std::fprintf(stderr, "rubi-robot-sim: the frame stream closed early\n");
        rc = 1;
        break;
      }
    }
  }
  grpc::Status s = close_stream(std::move(stream));
  if (!s.ok() && rc == 0) rc = Fail("StreamFrames", s);
  std::printf(
      "replayed %zu activities, %llu frames: %zu analysed (%zu faces, %zu known), %zu bad\n",
      script.activities.size(), static_cast<unsigned long long>(sequence), frames_ok.load(),
      faces.load(), known.load(), frames_bad.load());
  if (frames_ok != sequence && rc == 0) rc = 1;
  return rc;
}

// Enrols one person per detected face of each demo photo (a padded crop),
// named "photo<i>-<j>", unless the classroom already has them.
int EnrollDemo(const Rpc& rpc, const std::vector<std::string>& photos, SessionScript* script,
               const fs::path& crops_dir) {
  fs::create_directories(crops_dir);
  for (size_t i = 0; i < photos.size(); ++i) {
    v1::Frame frame;
    if (!ReadFile(photos[i], frame.mutable_image()->mutable_encoded())) return 1;
    frame.set_classroom_id(script->classroom);
    frame.set_camera_id("enrolment");
    grpc::ClientContext ctx;
    rpc.Deadline(&ctx, 120);
    v1::FrameAnalysis a;
    grpc::Status s = rpc.perception->AnalyzeFrame(&ctx, frame, &a);
    if (!s.ok()) return Fail("AnalyzeFrame " + photos[i], s);
    cv::Mat img = cv::imread(photos[i], cv::IMREAD_COLOR);
    for (int j = 0; j < std::min(a.faces_size(), 4); ++j) {
      const auto& b = a.faces(j).box();
      const float pad = 0.25f * std::max(b.width(), b.height());
      cv::Rect r(static_cast<int>(b.x() - pad), static_cast<int>(b.y() - pad),
                 static_cast<int>(b.width() + 2 * pad), static_cast<int>(b.height() + 2 * pad));
      r &= cv::Rect(0, 0, img.cols, img.rows);
      if (r.width < 24 || r.height < 24) continue;
      const fs::path crop = crops_dir / absl::StrFormat("photo%zu-%d.png", i + 1, j + 1);
      cv::imwrite(crop.string(), img(r));
      script->enroll.push_back(
          {absl::StrFormat("photo%zu-%d", i + 1, j + 1), {crop.string()}, true});
    }
  }
  return Enroll(rpc, *script);
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"rubi-robot-sim: replays classroom sessions against rubid"};
  app.require_subcommand(1);
  std::string target = "127.0.0.1:50051";
  app.add_option("--target", target, "rubid address");
  std::string token_file;
  app.add_option("--token-file", token_file,
                 "file holding a credential's token, sent as 'authorization: Bearer <token>'");
  rubi::client::TlsFlags tls_flags;
  rubi::client::AddTlsFlags(&app, &tls_flags);
  ReplayOptions ro;
  auto add_replay = [&](CLI::App* cmd) {
    cmd->add_option("--speed", ro.speed, "replay speed factor (0: as fast as possible)")
        ->check(CLI::Range(0.0, 1e6));
    cmd->add_option("--start", ro.start, "session start time (RFC 3339 or 'now')");
    cmd->add_flag("--tag-activity", ro.tag_activity,
                  "frames carry their activity id (default: rubid assigns them by time)");
    cmd->add_flag("--stream-per-activity", ro.stream_per_activity,
                  "a StreamFrames stream per activity instead of one for the session (behind a "
                  "load balancer the streams spread over the replicas)");
  };
  std::string script_path;
  bool enroll_only = false;
  auto* run = app.add_subcommand("run", "replay a session script");
  run->add_option("--script", script_path, "session script (YAML)")->required();
  run->add_flag("--enroll-only", enroll_only,
                "enrol the script's people and stop (the replay can follow later)");
  add_replay(run);

  std::string demo_dir = "var/models/face-api-demo", classroom = "demo-classroom",
              robot = "rubi-demo", crops_dir = "var/demo-crops";
  auto* demo = app.add_subcommand("demo", "enrol the demo photos' people and replay a session");
  demo->add_option("--demo-dir", demo_dir, "face-api demo photos (scripts/fetch-face-models.sh)");
  demo->add_option("--classroom", classroom);
  demo->add_option("--robot", robot);
  demo->add_option("--crops-dir", crops_dir, "where the enrolment crops are written");
  add_replay(demo);

  rubi::robot_sim::StudyOptions so;
  std::string out_dir;
  auto* make = app.add_subcommand("make-study", "write a scripted Yale study (script + truth)");
  make->add_option("--shared", so.shared_dir, "shared data folder (data/faces/yale)");
  make->add_option("--out", out_dir, "output folder")->required();
  make->add_option("--seed", so.seed);
  make->add_option("--children", so.children);
  make->add_option("--trials", so.trials_per_activity);
  make->add_option("--trial-seconds", so.trial_seconds);
  make->add_option("--frames-per-child", so.frames_per_attendee);
  make->add_option("--seek-pairs", so.seek_pairs);
  make->add_option("--avoid-pairs", so.avoid_pairs);
  make->add_option("--classroom", so.classroom);
  make->add_option("--robot", so.robot);
  CLI11_PARSE(app, argc, argv);

  if (*make) {
    auto study = rubi::robot_sim::MakeStudy(so);
    if (!study.ok()) {
      std::fprintf(stderr, "rubi-robot-sim: %s\n", std::string(study.status().message()).c_str());
      return 2;
    }
    fs::create_directories(out_dir);
    if (auto s = WriteSessionScript(study->script, fs::path(out_dir) / "session.yaml"); !s.ok()) {
      std::fprintf(stderr, "rubi-robot-sim: %s\n", std::string(s.message()).c_str());
      return 1;
    }
    std::ofstream(fs::path(out_dir) / "truth.json") << study->truth.dump(2) << "\n";
    std::printf("wrote %s/session.yaml (%zu activities) and truth.json\n", out_dir.c_str(),
                study->script.activities.size());
    return 0;
  }
  std::string token;
  if (!token_file.empty()) {
    auto read = rubi::client::ReadTokenFile(token_file);
    if (!read.ok()) {
      std::fprintf(stderr, "rubi-robot-sim: %s\n", std::string(read.status().message()).c_str());
      return 2;
    }
    token = *read;
  }
  auto tls = rubi::client::LoadTlsOptions(tls_flags);
  if (!tls.ok()) {
    std::fprintf(stderr, "rubi-robot-sim: %s\n", std::string(tls.status().message()).c_str());
    return 2;
  }
  Rpc rpc = Connect(target, token, *tls);
  if (*run) {
    auto script = rubi::robot_sim::LoadSessionScript(script_path);
    if (!script.ok()) {
      std::fprintf(stderr, "rubi-robot-sim: %s\n", std::string(script.status().message()).c_str());
      return 2;
    }
    if (int rc = Enroll(rpc, *script)) return rc;
    if (enroll_only) return 0;
    return Replay(rpc, *script, ro);
  }
  std::vector<std::string> photos;
  for (int i = 1; i <= 6; ++i) {
    fs::path p = fs::path(demo_dir) / absl::StrCat("sample", i, ".jpg");
    if (fs::is_regular_file(p)) photos.push_back(p.string());
  }
  if (photos.empty()) {
    std::fprintf(stderr,
                 "rubi-robot-sim: no sample*.jpg in %s; run scripts/fetch-face-models.sh first\n",
                 demo_dir.c_str());
    return 2;
  }
  SessionScript script = rubi::robot_sim::MakeDemoScript(photos, classroom, robot);
  if (int rc = EnrollDemo(rpc, photos, &script, crops_dir)) return rc;
  return Replay(rpc, script, ro);
}
