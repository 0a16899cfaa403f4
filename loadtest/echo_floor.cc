#include "loadtest/echo_floor.h"

namespace rubi::bench {
namespace {

using Clock = std::chrono::steady_clock;

// A reply as long as Observe's (top-k plus a posterior-sized payload).
void Fill(const EchoRequest& req, EchoResponse* resp) {
  resp->Clear();
  resp->set_step(req.step());
  auto* out = resp->mutable_values();
  out->Reserve(kEchoReplyFloats);
  for (int i = 0; i < kEchoReplyFloats; ++i) {
    out->Add(req.values_size() ? req.values(i % req.values_size()) : 0.f);
  }
}

class StreamReactor final : public grpc::ServerBidiReactor<EchoRequest, EchoResponse> {
 public:
  StreamReactor() { StartRead(&req_); }
  void OnReadDone(bool ok) override {
    if (!ok) {
      Finish(grpc::Status::OK);
      return;
    }
    Fill(req_, &resp_);
    StartWrite(&resp_);
  }
  void OnWriteDone(bool ok) override {
    if (!ok) {
      Finish(grpc::Status(grpc::StatusCode::CANCELLED, "write failed"));
      return;
    }
    StartRead(&req_);
  }
  void OnDone() override { delete this; }

 private:
  EchoRequest req_;
  EchoResponse resp_;
};

void SetDeadline(grpc::ClientContext* ctx, int seconds) {
  ctx->set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(seconds));
}

}  // namespace

grpc::ServerUnaryReactor* EchoService::Echo(grpc::CallbackServerContext* ctx,
                                            const EchoRequest* req, EchoResponse* resp) {
  Fill(*req, resp);
  grpc::ServerUnaryReactor* r = ctx->DefaultReactor();
  r->Finish(grpc::Status::OK);
  return r;
}

grpc::ServerBidiReactor<EchoRequest, EchoResponse>* EchoService::EchoStream(
    grpc::CallbackServerContext*) {
  return new StreamReactor();
}

long EchoUnary(BenchEcho::Stub* stub, const std::atomic<bool>& stop, const Record& rec,
               const std::vector<float>& payload) {
  EchoRequest req;
  req.mutable_values()->Add(payload.begin(), payload.end());
  EchoResponse resp;
  long errors = 0;
  while (!stop) {
    grpc::ClientContext ctx;
    SetDeadline(&ctx, 10);
    const Clock::time_point t0 = Clock::now();
    grpc::Status s = stub->Echo(&ctx, req, &resp);
    if (s.ok())
      rec(Clock::now() - t0);
    else
      ++errors;
  }
  return errors;
}

long EchoBidi(BenchEcho::Stub* stub, const std::atomic<bool>& stop, const Record& rec,
              const std::vector<float>& payload) {
  EchoRequest req;
  req.mutable_values()->Add(payload.begin(), payload.end());
  EchoResponse resp;
  grpc::ClientContext ctx;
  SetDeadline(&ctx, 3600);
  auto stream = stub->EchoStream(&ctx);
  long errors = 0;
  while (!stop) {
    const Clock::time_point t0 = Clock::now();
    if (!stream->Write(req) || !stream->Read(&resp)) {
      ++errors;
      break;
    }
    rec(Clock::now() - t0);
  }
  stream->WritesDone();
  if (!stream->Finish().ok()) ++errors;
  return errors;
}

}  // namespace rubi::bench
