#include "server/rubid_server.h"

#include <cstdio>
#include <filesystem>
#include <fstream>

#include "absl/strings/str_format.h"
#include "grpcpp/ext/proto_server_reflection_plugin.h"
#include "grpcpp/health_check_service_interface.h"
#include "spdlog/spdlog.h"

namespace rubi::server {
namespace {

constexpr char kServiceName[] = "rubi.v1.ActiveRecognition";

}  // namespace

RubidServer::RubidServer(const Config& config, std::unique_ptr<ModelRegistry> models,
                         const Clock* clock)
    : config_(config), models_(std::move(models)), clock_(clock) {}

absl::StatusOr<std::unique_ptr<RubidServer>> RubidServer::Start(
    const Config& config, std::unique_ptr<ModelRegistry> models, const Clock* clock) {
  auto s = std::unique_ptr<RubidServer>(new RubidServer(config, std::move(models), clock));
  s->metrics_.SetModelsLoaded(static_cast<int>(s->models_->models().size()));
  if (!config.metrics_listen.empty()) {
    if (absl::Status st = s->metrics_.Serve(config.metrics_listen); !st.ok()) return st;
  }

  EpisodeStoreOptions store_options;
  store_options.idle_timeout = absl::Seconds(config.idle_timeout_seconds);
  store_options.capacity = static_cast<size_t>(config.max_episodes);
  store_options.tombstones = static_cast<size_t>(config.tombstones);
  s->store_ = std::make_unique<EpisodeStore>(store_options, clock, s->metrics_.StoreHooks());
  s->handlers_ = std::make_unique<Handlers>(s->models_.get(), s->store_.get(), &s->metrics_, clock,
                                            config.default_max_steps);
  s->service_ = std::make_unique<ActiveRecognitionService>(s->handlers_.get(), &s->metrics_);

  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  builder.AddListeningPort(config.listen, grpc::InsecureServerCredentials(), &s->port_);
  // gRPC enables SO_REUSEPORT by default, which would let a second rubid
  // silently share a busy port; a busy port must be a startup error.
  builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
  builder.SetMaxReceiveMessageSize(static_cast<int>(config.max_message_bytes));
  builder.SetMaxSendMessageSize(static_cast<int>(config.max_message_bytes));
  builder.RegisterService(s->service_.get());
  s->server_ = builder.BuildAndStart();
  if (!s->server_ || s->port_ == 0) {
    s->server_.reset();
    return absl::UnavailableError(absl::StrFormat(
        "cannot listen for gRPC on %s: the address is invalid or the port is busy; set "
        "`listen` / --listen to another host:port (port 0 picks a free one)",
        config.listen));
  }
  grpc::HealthCheckServiceInterface* health = s->server_->GetHealthCheckService();
  if (health != nullptr) {
    health->SetServingStatus(true);
    health->SetServingStatus(kServiceName, true);
  }
  RubidServer* raw = s.get();
  s->reaper_ = std::thread([raw] { raw->ReaperLoop(); });
  return s;
}

void RubidServer::ReaperLoop() {
  while (!stop_reaper_.WaitForNotificationWithTimeout(absl::Seconds(1))) {
    size_t expired = store_->Sweep();
    if (expired > 0) spdlog::debug("expired {} idle episode(s)", expired);
  }
}

void RubidServer::Shutdown() {
  if (shut_down_) return;
  shut_down_ = true;
  if (server_) {
    if (auto* health = server_->GetHealthCheckService()) health->SetServingStatus(false);
    server_->Shutdown(
        std::chrono::system_clock::now() +
        std::chrono::milliseconds(static_cast<int64_t>(config_.shutdown_grace_seconds * 1000)));
    server_->Wait();
  }
  if (reaper_.joinable()) {
    stop_reaper_.Notify();
    reaper_.join();
  }
}

RubidServer::~RubidServer() { Shutdown(); }

absl::Status WritePortFile(const std::string& path, int port) {
  std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::trunc);
    out << port << "\n";
    out.close();
    if (!out) return absl::UnavailableError(absl::StrFormat("cannot write port file %s", tmp));
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) {
    return absl::UnavailableError(
        absl::StrFormat("cannot rename %s to %s: %s", tmp, path, ec.message()));
  }
  return absl::OkStatus();
}

}  // namespace rubi::server
