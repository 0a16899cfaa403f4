// Internals of rubi-loadgen's engine (loadgen.h has the contract), shared by
// loadgen_engine.cc (setup, robots, dashboard) and loadgen_run.cc (episodes,
// the run itself). Not an API.
#ifndef RUBI_LOADTEST_LOADGEN_ENGINE_H_
#define RUBI_LOADTEST_LOADGEN_ENGINE_H_

#include <condition_variable>
#include <map>
#include <memory>
#include <mutex>
#include <random>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "grpcpp/grpcpp.h"
#include "loadtest/loadgen.h"
#include "rubi/v1/active_recognition.grpc.pb.h"
#include "rubi/v1/analytics.grpc.pb.h"
#include "rubi/v1/classroom.grpc.pb.h"
#include "rubi/v1/people.grpc.pb.h"
#include "rubi/v1/perception.grpc.pb.h"

namespace rubi::loadgen::internal {

inline int64_t Ns(SteadyClock::duration d) {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(d).count();
}

inline std::chrono::system_clock::time_point ToSystem(TimePoint t) {
  return std::chrono::system_clock::now() +
         std::chrono::duration_cast<std::chrono::system_clock::duration>(t - SteadyClock::now());
}

inline std::string CodeName(int code) {
  return absl::StatusCodeToString(static_cast<absl::StatusCode>(code));
}

inline std::string Describe(const grpc::Status& s) {
  return absl::StrCat(CodeName(s.error_code()), ": ", s.error_message());
}

// One RPC kind's counters; called from gRPC and robot threads alike.
class Recorder {
 public:
  explicit Recorder(std::string kind) { stats_.kind = std::move(kind); }
  void Sent() {
    std::lock_guard<std::mutex> lock(mu_);
    ++stats_.sent;
  }
  void Finished(int code, TimePoint scheduled, TimePoint sent, TimePoint done) {
    std::lock_guard<std::mutex> lock(mu_);
    if (code != 0) {
      ++stats_.errors[CodeName(code)];
      return;
    }
    ++stats_.ok;
    stats_.latency_ns.Record(Ns(done - scheduled));
    stats_.service_ns.Record(Ns(done - sent));
  }
  void Dropped(uint64_t n) {
    std::lock_guard<std::mutex> lock(mu_);
    stats_.dropped += n;
  }
  void Skipped() {
    std::lock_guard<std::mutex> lock(mu_);
    ++stats_.skipped;
  }
  KindStats Snapshot() {
    std::lock_guard<std::mutex> lock(mu_);
    return stats_;
  }

 private:
  std::mutex mu_;
  KindStats stats_;
};

class Lag {
 public:
  void Record(TimePoint scheduled) {
    const int64_t ns = Ns(SteadyClock::now() - scheduled);
    std::lock_guard<std::mutex> lock(mu_);
    hist_.Record(ns);
  }
  LatencyHistogram Snapshot() {
    std::lock_guard<std::mutex> lock(mu_);
    return hist_;
  }

 private:
  std::mutex mu_;
  LatencyHistogram hist_;
};

class InFlight {
 public:
  void Add() {
    std::lock_guard<std::mutex> lock(mu_);
    ++n_;
  }
  void Done() {
    std::lock_guard<std::mutex> lock(mu_);
    if (--n_ == 0) cv_.notify_all();
  }
  int64_t count() {
    std::lock_guard<std::mutex> lock(mu_);
    return n_;
  }
  bool WaitZero(TimePoint until) {
    std::unique_lock<std::mutex> lock(mu_);
    return cv_.wait_until(lock, until, [this] { return n_ == 0; });
  }

 private:
  std::mutex mu_;
  std::condition_variable cv_;
  int64_t n_ = 0;
};

template <typename Req, typename Resp>
struct Call {
  grpc::ClientContext ctx;
  Req req;
  Resp resp;
  TimePoint scheduled, sent;
};

// One AOR episode chain. Only one call of a chain is outstanding at a time,
// so its fields need no lock (the event loop's and gRPC's hand-offs order them).
struct Slot {
  Slot(ArrivalSchedule s, uint64_t seed) : schedule(std::move(s)), rng(seed) {}
  ArrivalSchedule schedule;
  std::mt19937_64 rng;
  std::string episode_id;
  bool open = false, done = false;
  uint32_t step = 0;
  double angle = 0;
  int labels = 0;
  int true_label = 0;
};

class Engine {
 public:
  explicit Engine(const Options& o) : o_(o) {}
  absl::StatusOr<Report> Run();

 private:
  std::shared_ptr<grpc::Channel> NewChannel(const std::string& token) const;
  Recorder* AddKind(const std::string& kind);
  void Setup(Report* report);
  void Teardown(Report* report);
  grpc::Status StartActivity();  // sets activity_id_ when it succeeds
  grpc::Status EndActivity();    // ends activity_id_ now, clears it when it succeeds
  // `camera` numbers the frame sources 0 .. robots.count * robots.cameras - 1;
  // camera c belongs to robot c / robots.cameras.
  v1::Frame MakeFrame(int camera, uint64_t sequence, size_t image) const;

  template <typename Req, typename Resp, typename Start, typename Then>
  void Unary(Recorder* rec, TimePoint scheduled, Req req, Start start, Then then);

  void RobotStream(int camera);
  void FireFrame(int camera, TimePoint scheduled);
  void FireDashboard(TimePoint scheduled);
  void EpisodeStep(Slot* s, TimePoint scheduled);
  void Continue(Slot* s);

  const Options& o_;
  TimePoint start_, stop_, hard_end_;
  EventLoop* loop_ = nullptr;
  InFlight inflight_;
  Lag lag_;
  std::map<std::string, std::unique_ptr<Recorder>> recorders_;
  std::vector<std::string> kind_order_;

  std::vector<std::unique_ptr<v1::Perception::Stub>> robots_;  // a connection per robot
  std::unique_ptr<v1::ActiveRecognition::Stub> aor_;
  std::unique_ptr<v1::Classroom::Stub> robot_classroom_;  // the activity, robot's token
  std::unique_ptr<v1::Analytics::Stub> analytics_;
  std::unique_ptr<v1::Classroom::Stub> classroom_;
  std::unique_ptr<v1::People::Stub> people_;
  std::vector<std::unique_ptr<Slot>> slots_;
  std::vector<uint64_t> frame_seq_;  // unary frames: per-camera sequence (loop thread only)
  size_t dashboard_next_ = 0;        // loop thread only

  std::string model_;
  int labels_ = 0;
  std::string activity_id_;
  std::string activity_robot_;
  std::string stand_in_;  // person enrolled to make the classroom known, deleted afterwards
};

template <typename Req, typename Resp, typename Start, typename Then>
void Engine::Unary(Recorder* rec, TimePoint scheduled, Req req, Start start, Then then) {
  auto* c = new Call<Req, Resp>();
  c->req = std::move(req);
  c->scheduled = scheduled;
  c->sent = SteadyClock::now();
  c->ctx.set_deadline(ToSystem(std::min(c->sent + o_.call_timeout, hard_end_)));
  inflight_.Add();
  rec->Sent();
  start(&c->ctx, &c->req, &c->resp,
        [this, c, rec, then = std::move(then)](grpc::Status status) mutable {
          rec->Finished(status.error_code(), c->scheduled, c->sent, SteadyClock::now());
          then(status, c->resp);
          delete c;
          inflight_.Done();  // after `then`, whose follow-up call is already counted
        });
}

}  // namespace rubi::loadgen::internal

#endif  // RUBI_LOADTEST_LOADGEN_ENGINE_H_
