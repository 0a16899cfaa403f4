// rubi-loadgen: the AOR episode chains and the run itself (start, window,
// drain, report). The contract is in loadgen.h.
#include <fstream>
#include <thread>

#include "absl/strings/str_format.h"
#include "loadtest/loadgen_engine.h"

namespace rubi::loadgen {
namespace internal {
namespace {

// A belief of `labels` entries peaked on the true label, like a classifier
// that is fairly sure, with noise so that the posterior moves differently
// every step.
std::vector<float> Belief(Slot* s) {
  const int n = std::max(1, s->labels);
  std::vector<float> b(static_cast<size_t>(n), 1.0f);
  if (n == 1) return b;
  std::uniform_real_distribution<double> noise(0.5, 1.5);
  double sum = 0;
  for (int i = 0; i < n; ++i) {
    b[static_cast<size_t>(i)] =
        i == s->true_label ? 0.4f : static_cast<float>(0.6 / (n - 1) * noise(s->rng));
    sum += b[static_cast<size_t>(i)];
  }
  for (float& v : b) v = static_cast<float>(v / sum);
  return b;
}

double LoadAverage() {
  std::ifstream in("/proc/loadavg");
  double one = -1;
  if (!(in >> one)) return -1;
  return one;
}

}  // namespace

void Engine::EpisodeStep(Slot* s, TimePoint scheduled) {
  lag_.Record(scheduled);
  if (!s->open) {
    v1::StartEpisodeRequest req;
    req.set_arm(o_.episodes.arm == "right" ? v1::ARM_RIGHT : v1::ARM_LEFT);
    req.set_model(model_);
    req.set_belief_update(o_.episodes.belief_update == "dirichlet" ? v1::BELIEF_UPDATE_DIRICHLET
                                                                   : v1::BELIEF_UPDATE_NAIVE_BAYES);
    req.set_max_steps(o_.episodes.max_steps);
    Unary<v1::StartEpisodeRequest, v1::StartEpisodeResponse>(
        recorders_.at("StartEpisode").get(), scheduled, std::move(req),
        [this](auto* c, auto* q, auto* r, auto cb) {
          aor_->async()->StartEpisode(c, q, r, std::move(cb));
        },
        [this, s](const grpc::Status& status, const v1::StartEpisodeResponse& r) {
          if (status.ok()) {
            s->open = true;
            s->done = false;
            s->step = 0;
            s->episode_id = r.episode_id();
            s->labels = labels_ > 0 ? labels_ : static_cast<int>(r.num_labels());
            s->true_label =
                static_cast<int>(s->rng() % static_cast<uint64_t>(std::max(1, s->labels)));
            s->angle = r.has_first_action() ? r.first_action().target_angle()
                                            : 0.5 * (r.min_angle() + r.max_angle());
          }
          Continue(s);
        });
  } else if (s->done) {
    v1::EndEpisodeRequest req;
    req.set_episode_id(s->episode_id);
    Unary<v1::EndEpisodeRequest, v1::EndEpisodeResponse>(
        recorders_.at("EndEpisode").get(), scheduled, std::move(req),
        [this](auto* c, auto* q, auto* r, auto cb) {
          aor_->async()->EndEpisode(c, q, r, std::move(cb));
        },
        [this, s](const grpc::Status&, const v1::EndEpisodeResponse&) {
          s->open = false;  // ended or not, the next episode starts afresh
          Continue(s);
        });
  } else {
    v1::ObserveRequest req;
    req.set_episode_id(s->episode_id);
    req.set_wrist_angle(s->angle);
    req.set_step(s->step + 1);
    for (float p : Belief(s)) req.mutable_belief()->add_probabilities(p);
    Unary<v1::ObserveRequest, v1::ObserveResponse>(
        recorders_.at("Observe").get(), scheduled, std::move(req),
        [this](auto* c, auto* q, auto* r, auto cb) {
          aor_->async()->Observe(c, q, r, std::move(cb));
        },
        [this, s](const grpc::Status& status, const v1::ObserveResponse& r) {
          if (!status.ok()) {
            s->done = true;  // end it and start another
          } else {
            s->step = r.step();
            s->done = r.done();
            if (!r.done() && r.has_next_action()) s->angle = r.next_action().target_angle();
          }
          Continue(s);
        });
  }
}

void Engine::Continue(Slot* s) {
  const TimePoint next = start_ + s->schedule.Next();
  if (loop_->Post(next, [this, s, next] { EpisodeStep(s, next); })) return;
  if (!s->open) return;
  // The window is over: end the open episode now rather than leave it to
  // rubid's idle timeout. Charged from now, as nothing scheduled it.
  s->open = false;
  v1::EndEpisodeRequest req;
  req.set_episode_id(s->episode_id);
  Unary<v1::EndEpisodeRequest, v1::EndEpisodeResponse>(
      recorders_.at("EndEpisode").get(), SteadyClock::now(), std::move(req),
      [this](auto* c, auto* q, auto* r, auto cb) {
        aor_->async()->EndEpisode(c, q, r, std::move(cb));
      },
      [](const grpc::Status&, const v1::EndEpisodeResponse&) {});
}

absl::StatusOr<Report> Engine::Run() {
  if (absl::Status s = ValidateOptions(o_); !s.ok()) return s;
  Report report;
  report.target = o_.target;
  report.arrivals = o_.arrivals == Arrivals::kFixed ? "fixed" : "poisson";
  if (o_.robots.count > 0) report.frames_source = o_.frames_source;

  const std::shared_ptr<grpc::Channel> robot_channel = NewChannel(o_.token);
  aor_ = v1::ActiveRecognition::NewStub(robot_channel);
  robot_classroom_ = v1::Classroom::NewStub(robot_channel);
  const std::shared_ptr<grpc::Channel> dashboard_channel =
      NewChannel(o_.dashboard_token.empty() ? o_.token : o_.dashboard_token);
  analytics_ = v1::Analytics::NewStub(dashboard_channel);
  classroom_ = v1::Classroom::NewStub(dashboard_channel);
  people_ = v1::People::NewStub(dashboard_channel);
  for (int r = 0; r < o_.robots.count; ++r) {
    robots_.push_back(v1::Perception::NewStub(NewChannel(o_.token)));
  }
  const int n_cameras = o_.robots.count * o_.robots.cameras;
  frame_seq_.assign(static_cast<size_t>(n_cameras), 0);
  if (!robot_channel->WaitForConnected(ToSystem(SteadyClock::now() + o_.call_timeout))) {
    return absl::UnavailableError(absl::StrFormat(
        "cannot connect to rubid at --target %s within %.0f s (is it running? TLS flags right?)",
        o_.target, std::chrono::duration<double>(o_.call_timeout).count()));
  }

  std::map<std::string, double> metrics_before;
  if (!o_.metrics_target.empty()) {
    auto text = ScrapeMetrics(o_.metrics_target, 2000);
    if (text.ok()) {
      metrics_before = ParseMetricsText(*text);
    } else {
      report.server.error = std::string(text.status().message());
    }
  }
  Setup(&report);

  if (o_.robots.count > 0) AddKind(o_.robots.rpc == "stream" ? "StreamFrames" : "AnalyzeFrame");
  if (o_.episodes.concurrent > 0) {
    for (const char* k : {"StartEpisode", "Observe", "EndEpisode"}) AddKind(k);
  }
  if (o_.dashboard.qps > 0) {
    for (const auto& rpc : o_.dashboard.rpcs) AddKind(rpc);
  }

  // A short lead so that the first arrivals are not late by our own setup.
  start_ = SteadyClock::now() + std::chrono::milliseconds(20);
  stop_ = start_ + o_.duration;
  hard_end_ = stop_ + o_.drain;
  EventLoop loop(stop_);
  loop_ = &loop;

  if (n_cameras > 0 && o_.robots.rpc == "unary") {
    for (int r = 0; r < n_cameras; ++r) {
      const auto phase =
          std::chrono::nanoseconds(static_cast<int64_t>(1e9 * r / (o_.robots.fps * n_cameras)));
      StartSource(&loop, start_,
                  ArrivalSchedule(Arrivals::kFixed, o_.robots.fps, o_.seed + r, phase),
                  [this, r](TimePoint t) { FireFrame(r, t); });
    }
  }
  if (o_.dashboard.qps > 0) {
    StartSource(&loop, start_, ArrivalSchedule(o_.arrivals, o_.dashboard.qps, o_.seed * 7919 + 1),
                [this](TimePoint t) { FireDashboard(t); });
  }
  const int m = o_.episodes.concurrent;
  for (int i = 0; i < m; ++i) {
    const double rate = o_.episodes.calls_per_second;
    const auto phase = std::chrono::nanoseconds(static_cast<int64_t>(1e9 * i / (rate * m)));
    slots_.push_back(std::make_unique<Slot>(ArrivalSchedule(Arrivals::kFixed, rate, 0, phase),
                                            o_.seed + 1000 + static_cast<uint64_t>(i)));
  }
  for (auto& s : slots_) Continue(s.get());

  std::vector<std::thread> robot_threads;
  if (o_.robots.rpc == "stream") {
    for (int c = 0; c < n_cameras; ++c) robot_threads.emplace_back([this, c] { RobotStream(c); });
  }
  loop.Run();
  for (auto& t : robot_threads) t.join();
  // Every call's deadline is at most hard_end_, so this wait is bounded; the
  // slack covers gRPC delivering the deadline's callbacks.
  if (!inflight_.WaitZero(hard_end_ + std::chrono::seconds(5))) {
    report.notes.push_back(absl::StrFormat(
        "%d calls were still outstanding 5 s after their deadlines", inflight_.count()));
    inflight_.WaitZero(TimePoint::max());  // they reference this engine
  }
  const TimePoint drained = SteadyClock::now();
  Teardown(&report);

  if (!o_.metrics_target.empty() && report.server.error.empty()) {
    auto text = ScrapeMetrics(o_.metrics_target, 2000);
    if (text.ok()) {
      DiffMetrics(metrics_before, ParseMetricsText(*text), &report.server);
    } else {
      report.server.error = std::string(text.status().message());
    }
  }

  report.duration_s = std::chrono::duration<double>(o_.duration).count();
  report.drain_s = std::max(0.0, std::chrono::duration<double>(drained - stop_).count());
  for (const auto& kind : kind_order_) report.kinds.push_back(recorders_.at(kind)->Snapshot());
  report.lag_ns = lag_.Snapshot();
  for (const auto& k : report.kinds) {
    if ((k.kind == "StreamFrames" || k.kind == "AnalyzeFrame") &&
        k.errors.count("FAILED_PRECONDITION")) {
      report.notes.push_back(
          "frames were refused with FAILED_PRECONDITION: rubid runs without its face models "
          "(faces.enabled; scripts/fetch-face-models.sh), or run with --robots 0");
    }
  }
  if (report.lag_ns.Percentile(0.99) > 10'000'000) {
    report.notes.push_back(
        "the generator itself fired arrivals > 10 ms late at p99 (CPU-starved?): its latencies "
        "still count from the schedule, but the offered load was burstier than asked");
  }
  report.load_average_1m = LoadAverage();
  return report;
}

}  // namespace internal

absl::StatusOr<Report> Run(const Options& options) {
  internal::Engine engine(options);
  return engine.Run();
}

}  // namespace rubi::loadgen
