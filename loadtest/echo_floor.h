// The echo floor of rubi-bench-aor: a bare callback-API service whose
// messages are shaped like Observe's (kEchoInFloats in, kEchoReplyFloats
// out), and the two caller loops that drive it (unary, bidi ping-pong). Any
// difference to rubid under the same callers is rubid's own work.
#ifndef RUBI_LOADTEST_ECHO_FLOOR_H_
#define RUBI_LOADTEST_ECHO_FLOOR_H_

#include <atomic>
#include <chrono>
#include <functional>
#include <vector>

#include "grpcpp/grpcpp.h"
#include "proto/bench_echo.grpc.pb.h"

namespace rubi::bench {

inline constexpr int kEchoReplyFloats = 150;

// Called after each measured round trip with its latency.
using Record = std::function<void(std::chrono::steady_clock::duration)>;

class EchoService final : public BenchEcho::CallbackService {
 public:
  grpc::ServerUnaryReactor* Echo(grpc::CallbackServerContext* ctx, const EchoRequest* req,
                                 EchoResponse* resp) override;
  grpc::ServerBidiReactor<EchoRequest, EchoResponse>* EchoStream(
      grpc::CallbackServerContext*) override;
};

// Loop until `stop`; return the number of failed calls.
long EchoUnary(BenchEcho::Stub* stub, const std::atomic<bool>& stop, const Record& rec,
               const std::vector<float>& payload);
long EchoBidi(BenchEcho::Stub* stub, const std::atomic<bool>& stop, const Record& rec,
              const std::vector<float>& payload);

}  // namespace rubi::bench

#endif  // RUBI_LOADTEST_ECHO_FLOOR_H_
