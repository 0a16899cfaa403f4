// Fairness measurement shared by rubi-bench-fairness (loadtest/bench_fairness.cc)
// and tests/server/frame_scheduling_test.cc: a "robot" client sends small
// frames one at a time (AnalyzeFrame, a short pause between them) while
// another client, on its own connection, floods rubid with big frames
// (`flood_calls` AnalyzeFrame calls always in flight). Solo and flooded
// phases alternate `rounds` times in one run, so machine noise hits both;
// the robot's p99 latency of each phase and their ratio come back.
// Header-only; needs grpc++ and the generated rubi.v1 stubs.
#ifndef RUBI_LOADTEST_FAIRNESS_H_
#define RUBI_LOADTEST_FAIRNESS_H_

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "grpcpp/grpcpp.h"
#include "rubi/v1/perception.grpc.pb.h"

namespace rubi::loadgen {

struct FairnessOptions {
  std::string target = "127.0.0.1:50051";
  std::string small_image;  // encoded (JPEG/PNG) bytes
  std::string big_image;
  std::string classroom = "fairness-bench";
  int samples = 40;  // robot frames per phase and round
  int rounds = 2;
  int flood_calls = 4;
  std::chrono::milliseconds gap{20};            // between the robot's frames
  std::chrono::milliseconds flood_warmup{300};  // flood running before the robot measures
  std::chrono::seconds call_timeout{30};
};

struct FairnessResult {
  double solo_p99_ms = 0;
  double flooded_p99_ms = 0;
  double solo_p50_ms = 0;
  double flooded_p50_ms = 0;
  double ratio = 0;  // flooded p99 / solo p99
  int robot_frames = 0;
  int flood_frames = 0;  // answered OK during the run
  int errors = 0;        // calls that did not answer OK (robot or flood)
  std::string first_error;
};

inline double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  size_t rank = static_cast<size_t>(std::ceil(q * static_cast<double>(v.size())));
  rank = std::clamp<size_t>(rank, 1, v.size());
  return v[rank - 1];
}

// A channel on its own TCP connection (its own client key at rubid).
inline std::shared_ptr<grpc::Channel> OwnConnection(const std::string& target, int tag) {
  grpc::ChannelArguments args;
  args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
  args.SetInt("rubi.fairness.client", tag);
  args.SetMaxSendMessageSize(64 << 20);
  args.SetMaxReceiveMessageSize(64 << 20);
  return grpc::CreateCustomChannel(target, grpc::InsecureChannelCredentials(), args);
}

inline FairnessResult MeasureFairness(const FairnessOptions& o) {
  FairnessResult r;
  auto robot = v1::Perception::NewStub(OwnConnection(o.target, 1));
  auto flood_channel = OwnConnection(o.target, 2);
  std::atomic<int> errors{0}, flood_ok{0};
  std::string first_error;
  std::atomic<bool> have_error{false};
  auto note_error = [&](const grpc::Status& s) {
    ++errors;
    bool expected = false;
    if (have_error.compare_exchange_strong(expected, true)) {
      first_error = std::to_string(s.error_code()) + ": " + s.error_message();
    }
  };
  auto frame = [&](const std::string& image, uint64_t seq) {
    v1::Frame f;
    f.set_classroom_id(o.classroom);
    f.set_camera_id("fairness");
    f.set_sequence(seq);
    f.mutable_image()->set_encoded(image);
    return f;
  };
  auto call = [&](v1::Perception::Stub* stub, const v1::Frame& f) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + o.call_timeout);
    v1::FrameAnalysis a;
    return stub->AnalyzeFrame(&ctx, f, &a);
  };
  // The robot: `samples` small frames, one at a time; latencies in ms.
  auto robot_phase = [&](std::vector<double>* out) {
    for (int i = 0; i < o.samples; ++i) {
      const v1::Frame f = frame(o.small_image, static_cast<uint64_t>(i));
      const auto t0 = std::chrono::steady_clock::now();
      grpc::Status s = call(robot.get(), f);
      const double ms =
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
      if (s.ok()) {
        out->push_back(ms);
      } else {
        note_error(s);
      }
      std::this_thread::sleep_for(o.gap);
    }
  };
  // Warm both paths up (first calls build caches and connections).
  {
    std::vector<double> ignored;
    robot_phase(&ignored);
    auto stub = v1::Perception::NewStub(flood_channel);
    (void)call(stub.get(), frame(o.big_image, 0));
  }
  std::vector<double> solo, flooded;
  for (int round = 0; round < o.rounds; ++round) {
    robot_phase(&solo);
    std::atomic<bool> stop{false};
    std::vector<std::thread> flood;
    for (int t = 0; t < o.flood_calls; ++t) {
      flood.emplace_back([&, t] {
        auto stub = v1::Perception::NewStub(flood_channel);
        uint64_t seq = static_cast<uint64_t>(t) << 32;
        while (!stop.load()) {
          grpc::Status s = call(stub.get(), frame(o.big_image, ++seq));
          if (s.ok()) {
            ++flood_ok;
          } else {
            note_error(s);
          }
        }
      });
    }
    std::this_thread::sleep_for(o.flood_warmup);
    robot_phase(&flooded);
    stop = true;
    for (auto& t : flood) t.join();
  }
  r.robot_frames = static_cast<int>(solo.size() + flooded.size());
  r.flood_frames = flood_ok.load();
  r.errors = errors.load();
  r.first_error = first_error;
  r.solo_p99_ms = Percentile(solo, 0.99);
  r.flooded_p99_ms = Percentile(flooded, 0.99);
  r.solo_p50_ms = Percentile(solo, 0.5);
  r.flooded_p50_ms = Percentile(flooded, 0.5);
  r.ratio = r.solo_p99_ms > 0 ? r.flooded_p99_ms / r.solo_p99_ms : 0;
  return r;
}

}  // namespace rubi::loadgen

#endif  // RUBI_LOADTEST_FAIRNESS_H_
