// rubi-loadgen's traffic (the contract is in loadgen.h): channels, setup,
// robots and dashboard reads. Unary calls use gRPC's callback API so that an
// arrival never waits for an answer; each robot's StreamFrames stream has a
// writer (its own thread, on the schedule) and a reader thread matching
// analyses to frames by sequence number.
#include "loadtest/loadgen_engine.h"

#include <unistd.h>

#include <thread>

#include "absl/strings/str_format.h"

namespace rubi::loadgen::internal {

// The one place where rubi-loadgen makes channels: the client library's
// MakeChannel (bearer token interceptor, TLS), with a private subchannel
// pool so that every channel is its own TCP connection, as separate robots
// and dashboards would be.
std::shared_ptr<grpc::Channel> Engine::NewChannel(const std::string& token) const {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(o_.max_message_bytes);
  args.SetMaxSendMessageSize(o_.max_message_bytes);
  args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
  return client::MakeChannel(o_.target, args, token, o_.tls);
}

Recorder* Engine::AddKind(const std::string& kind) {
  auto& slot = recorders_[kind];
  if (!slot) {
    slot = std::make_unique<Recorder>(kind);
    kind_order_.push_back(kind);
  }
  return slot.get();
}

void Engine::Setup(Report* report) {
  const auto deadline = [this] {
    return std::chrono::system_clock::now() +
           std::chrono::duration_cast<std::chrono::system_clock::duration>(o_.call_timeout);
  };
  model_ = o_.episodes.model;
  if (o_.episodes.concurrent > 0) {
    grpc::ClientContext ctx;
    ctx.set_deadline(deadline());
    v1::GetModelInfoRequest req;
    req.set_model(o_.episodes.model);
    v1::GetModelInfoResponse resp;
    grpc::Status s = aor_->GetModelInfo(&ctx, req, &resp);
    if (!s.ok()) {
      report->notes.push_back(absl::StrCat("setup: GetModelInfo failed (", Describe(s),
                                           "); episodes take StartEpisode's num_labels"));
    } else if (resp.models_size() == 0) {
      report->notes.push_back("setup: GetModelInfo lists no model");
    } else {
      model_ = resp.models(0).name();
      labels_ = static_cast<int>(resp.models(0).num_labels());
    }
  }
  if (o_.robots.count > 0 || o_.dashboard.qps > 0) {
    activity_robot_ = absl::StrFormat("loadgen-%d-%d", getpid(),
                                      std::chrono::duration_cast<std::chrono::seconds>(
                                          std::chrono::system_clock::now().time_since_epoch())
                                          .count());
    grpc::Status s = StartActivity();
    // rubid opens activities only in a classroom it knows (someone enrolled or an activity
    // recorded). A fresh store knows none: enrol a stand-in (a frame as a face crop, so no
    // detection is needed; deleted afterwards) and try again.
    if (s.error_code() == grpc::StatusCode::NOT_FOUND && !o_.frames.empty()) {
      grpc::ClientContext ctx;
      ctx.set_deadline(deadline());
      v1::EnrollPersonRequest req;
      req.set_classroom_id(o_.classroom);
      req.set_name("loadgen stand-in");
      req.set_role(v1::ROLE_ADULT);
      v1::EnrollmentImage* image = req.add_images();
      image->mutable_image()->set_encoded(o_.frames[0]);
      image->set_is_face_crop(true);
      v1::Person person;
      grpc::Status enrolled = people_->EnrollPerson(&ctx, req, &person);
      if (enrolled.ok()) {
        stand_in_ = person.person_id();
        report->notes.push_back(absl::StrCat("setup: classroom ", o_.classroom,
                                             " was unknown to rubid; enrolled a stand-in person ",
                                             stand_in_, " (deleted afterwards)"));
        s = StartActivity();
      } else {
        report->notes.push_back(absl::StrCat("setup: enrolling a stand-in in unknown classroom ",
                                             o_.classroom, " failed (", Describe(enrolled), ")"));
      }
    }
    // GetExpressionTimeline wants an ended trial of the activity: a first, short one, then
    // the one the frames' sightings go to for the run.
    if (s.ok()) s = EndActivity();
    if (s.ok()) s = StartActivity();
    if (!s.ok()) {
      report->notes.push_back(absl::StrCat(
          "setup: opening activity 'loadgen' in classroom ", o_.classroom, " failed (", Describe(s),
          "); analytics reads of a classroom rubid does not know answer NOT_FOUND"));
    }
  }
}

grpc::Status Engine::EndActivity() {
  grpc::ClientContext ctx;
  ctx.set_deadline(ToSystem(SteadyClock::now() + o_.call_timeout));
  v1::EndActivityRequest req;
  req.set_activity_id(activity_id_);
  const int64_t now_ns = std::chrono::duration_cast<std::chrono::nanoseconds>(
                             std::chrono::system_clock::now().time_since_epoch())
                             .count();
  req.mutable_end_time()->set_seconds(now_ns / 1000000000);
  req.mutable_end_time()->set_nanos(static_cast<int32_t>(now_ns % 1000000000));
  v1::EndActivityResponse resp;
  grpc::Status s = robot_classroom_->EndActivity(&ctx, req, &resp);
  if (s.ok()) activity_id_.clear();
  return s;
}

grpc::Status Engine::StartActivity() {
  grpc::ClientContext ctx;
  ctx.set_deadline(ToSystem(SteadyClock::now() + o_.call_timeout));
  v1::StartActivityRequest req;
  req.set_classroom_id(o_.classroom);
  req.set_robot_id(activity_robot_);
  req.set_name("loadgen");
  req.set_kind(v1::ACTIVITY_KIND_GAME);
  const int64_t now_ns = std::chrono::duration_cast<std::chrono::nanoseconds>(
                             std::chrono::system_clock::now().time_since_epoch())
                             .count();
  req.mutable_start_time()->set_seconds(now_ns / 1000000000);
  req.mutable_start_time()->set_nanos(static_cast<int32_t>(now_ns % 1000000000));
  v1::StartActivityResponse resp;
  grpc::Status s = robot_classroom_->StartActivity(&ctx, req, &resp);
  if (s.ok()) activity_id_ = resp.activity_id();
  return s;
}

void Engine::Teardown(Report* report) {
  if (!stand_in_.empty()) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
    v1::DeletePersonRequest req;
    req.set_person_id(stand_in_);
    v1::DeletePersonResponse resp;
    grpc::Status s = people_->DeletePerson(&ctx, req, &resp);
    if (!s.ok()) {
      report->notes.push_back(
          absl::StrCat("teardown: DeletePerson ", stand_in_, " failed (", Describe(s), ")"));
    }
  }
  if (activity_id_.empty()) return;
  const std::string id = activity_id_;
  if (grpc::Status s = EndActivity(); !s.ok()) {
    report->notes.push_back(
        absl::StrCat("teardown: EndActivity ", id, " failed (", Describe(s), ")"));
  }
}

v1::Frame Engine::MakeFrame(int camera, uint64_t sequence, size_t image) const {
  v1::Frame f;
  size_t index = image % o_.frames.size();
  if (o_.scene_frames > 0) {
    const size_t len = static_cast<size_t>(o_.scene_frames);
    const size_t scenes = std::max<size_t>(1, o_.frames.size() / len);
    index = (static_cast<size_t>(camera) % scenes) * len + image % len;
  }
  f.mutable_image()->set_encoded(o_.frames[index]);
  f.set_camera_id(absl::StrCat("cam", camera % o_.robots.cameras));
  f.set_robot_id(absl::StrCat("loadgen-robot-", camera / o_.robots.cameras));
  f.set_classroom_id(o_.classroom);
  f.set_activity_id(activity_id_);
  f.set_sequence(sequence);
  const auto now = std::chrono::system_clock::now().time_since_epoch();
  const int64_t ns = std::chrono::duration_cast<std::chrono::nanoseconds>(now).count();
  f.mutable_capture_time()->set_seconds(ns / 1000000000);
  f.mutable_capture_time()->set_nanos(static_cast<int32_t>(ns % 1000000000));
  return f;
}

void Engine::RobotStream(int camera) {
  Recorder* rec = recorders_.at("StreamFrames").get();
  const double rate = o_.robots.fps;
  const int cameras = o_.robots.count * o_.robots.cameras;
  ArrivalSchedule schedule(
      Arrivals::kFixed, rate, o_.seed + static_cast<uint64_t>(camera),
      std::chrono::nanoseconds(static_cast<int64_t>(1e9 * camera / (rate * cameras))));
  TimePoint next = start_ + schedule.Next();
  uint64_t seq = 0;
  size_t image = static_cast<size_t>(camera);
  v1::Perception::Stub* robot = robots_[static_cast<size_t>(camera / o_.robots.cameras)].get();
  while (next < stop_) {
    grpc::ClientContext ctx;
    ctx.set_deadline(ToSystem(hard_end_));
    auto stream = robot->StreamFrames(&ctx);
    std::mutex mu;
    std::map<uint64_t, std::pair<TimePoint, TimePoint>> pending;  // seq -> scheduled, sent
    std::thread reader([&] {
      v1::FrameAnalysis a;
      while (stream->Read(&a)) {
        const TimePoint now = SteadyClock::now();
        std::lock_guard<std::mutex> lock(mu);
        auto it = pending.find(a.sequence());
        if (it == pending.end()) continue;
        // Frames before this one that got no analysis were replaced (DROP_OLDEST).
        rec->Dropped(static_cast<uint64_t>(std::distance(pending.begin(), it)));
        rec->Finished(a.has_error() ? a.error().code() : 0, it->second.first, it->second.second,
                      now);
        pending.erase(pending.begin(), std::next(it));
      }
    });
    bool first = true;
    while (next < stop_) {
      std::this_thread::sleep_until(next);
      v1::Frame frame = MakeFrame(camera, ++seq, image++);
      if (first) {
        frame.set_drop_policy(o_.robots.drop_policy == "wait" ? v1::DROP_POLICY_WAIT
                                                              : v1::DROP_POLICY_DROP_OLDEST);
        first = false;
      }
      lag_.Record(next);
      {
        std::lock_guard<std::mutex> lock(mu);
        pending[seq] = {next, SteadyClock::now()};
      }
      rec->Sent();
      next = start_ + schedule.Next();
      if (!stream->Write(frame)) break;  // broken; Finish says why
    }
    stream->WritesDone();
    reader.join();
    const grpc::Status status = stream->Finish();
    // Frames still unanswered share the stream's fate (UNKNOWN if it ended OK,
    // which rubid's contract rules out).
    const int code = status.ok() ? static_cast<int>(grpc::StatusCode::UNKNOWN)
                                 : static_cast<int>(status.error_code());
    const TimePoint now = SteadyClock::now();
    for (const auto& [s, times] : pending) rec->Finished(code, times.first, times.second, now);
    if (!status.ok() && next < stop_) {
      std::this_thread::sleep_until(std::min(now + std::chrono::milliseconds(200), stop_));
    }
  }
}

void Engine::FireFrame(int camera, TimePoint scheduled) {
  lag_.Record(scheduled);
  Recorder* rec = recorders_.at("AnalyzeFrame").get();
  if (inflight_.count() >= o_.max_in_flight) return rec->Skipped();
  const uint64_t seq = ++frame_seq_[static_cast<size_t>(camera)];
  v1::Perception::Stub* robot = robots_[static_cast<size_t>(camera / o_.robots.cameras)].get();
  Unary<v1::Frame, v1::FrameAnalysis>(
      rec, scheduled, MakeFrame(camera, seq, static_cast<size_t>(camera) + seq),
      [robot](auto* ctx, auto* rq, auto* rs, auto cb) {
        robot->async()->AnalyzeFrame(ctx, rq, rs, std::move(cb));
      },
      [](const grpc::Status&, const v1::FrameAnalysis&) {});
}

void Engine::FireDashboard(TimePoint scheduled) {
  lag_.Record(scheduled);
  const std::string& rpc = o_.dashboard.rpcs[dashboard_next_++ % o_.dashboard.rpcs.size()];
  Recorder* rec = recorders_.at(rpc).get();
  if (inflight_.count() >= o_.max_in_flight) return rec->Skipped();
  const auto ignore = [](const grpc::Status&, const auto&) {};
  if (rpc == "GetRubiGram") {
    v1::GetRubiGramRequest req;
    req.set_classroom_id(o_.classroom);
    Unary<v1::GetRubiGramRequest, v1::RubiGram>(
        rec, scheduled, std::move(req),
        [this](auto* c, auto* q, auto* r, auto cb) {
          analytics_->async()->GetRubiGram(c, q, r, std::move(cb));
        },
        ignore);
  } else if (rpc == "GetActivityPreferences") {
    v1::GetActivityPreferencesRequest req;
    req.set_classroom_id(o_.classroom);
    Unary<v1::GetActivityPreferencesRequest, v1::ActivityPreferences>(
        rec, scheduled, std::move(req),
        [this](auto* c, auto* q, auto* r, auto cb) {
          analytics_->async()->GetActivityPreferences(c, q, r, std::move(cb));
        },
        ignore);
  } else if (rpc == "GetExpressionTimeline") {
    v1::GetExpressionTimelineRequest req;
    req.set_classroom_id(o_.classroom);
    req.set_activity_name("loadgen");
    req.set_bin_width_seconds(10);
    Unary<v1::GetExpressionTimelineRequest, v1::ExpressionTimeline>(
        rec, scheduled, std::move(req),
        [this](auto* c, auto* q, auto* r, auto cb) {
          analytics_->async()->GetExpressionTimeline(c, q, r, std::move(cb));
        },
        ignore);
  } else if (rpc == "ListActivities") {
    v1::ListActivitiesRequest req;
    req.set_classroom_id(o_.classroom);
    Unary<v1::ListActivitiesRequest, v1::ListActivitiesResponse>(
        rec, scheduled, std::move(req),
        [this](auto* c, auto* q, auto* r, auto cb) {
          classroom_->async()->ListActivities(c, q, r, std::move(cb));
        },
        ignore);
  } else {  // ListPeople (ValidateOptions admits no other name)
    v1::ListPeopleRequest req;
    req.set_classroom_id(o_.classroom);
    Unary<v1::ListPeopleRequest, v1::ListPeopleResponse>(
        rec, scheduled, std::move(req),
        [this](auto* c, auto* q, auto* r, auto cb) {
          people_->async()->ListPeople(c, q, r, std::move(cb));
        },
        ignore);
  }
}

}  // namespace rubi::loadgen::internal
