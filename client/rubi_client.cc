#include "client/rubi_client.h"

#include <fstream>
#include <future>
#include <sstream>
#include <vector>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "grpcpp/generic/generic_stub.h"
#include "grpcpp/support/client_interceptor.h"

namespace rubi::client {
namespace {
// The load balancer's episode-affinity key (server/active_recognition_service.h).
constexpr char kEpisodeIdMetadata[] = "rubi-episode-id";

// Only ids that can be a header value; a malformed one goes without (rubid
// names what is wrong with it).
void AddEpisodeAffinity(grpc::ClientContext* ctx, const std::string& episode_id) {
  if (episode_id.empty() || episode_id.size() > 64) return;
  for (char c : episode_id) {
    if (!((c >= '0' && c <= '9') || (c >= 'a' && c <= 'z') || c == '_')) return;
  }
  ctx->AddMetadata(kEpisodeIdMetadata, episode_id);
}
}  // namespace

namespace {

namespace gx = grpc::experimental;

class BearerInterceptor final : public gx::Interceptor {
 public:
  explicit BearerInterceptor(const std::string* value) : value_(value) {}
  void Intercept(gx::InterceptorBatchMethods* methods) override {
    if (methods->QueryInterceptionHookPoint(
            gx::InterceptionHookPoints::PRE_SEND_INITIAL_METADATA)) {
      methods->GetSendInitialMetadata()->insert({"authorization", *value_});
    }
    methods->Proceed();
  }

 private:
  const std::string* value_;
};

class BearerInterceptorFactory final : public gx::ClientInterceptorFactoryInterface {
 public:
  explicit BearerInterceptorFactory(const std::string& token) : value_("Bearer " + token) {}
  gx::Interceptor* CreateClientInterceptor(gx::ClientRpcInfo* /*info*/) override {
    return new BearerInterceptor(&value_);
  }

 private:
  const std::string value_;  // outlives the interceptors: the channel owns the factory
};

}  // namespace

std::shared_ptr<grpc::Channel> MakeChannel(const std::string& target,
                                           const grpc::ChannelArguments& args,
                                           const std::string& token, const TlsOptions& tls) {
  std::shared_ptr<grpc::ChannelCredentials> credentials = grpc::InsecureChannelCredentials();
  grpc::ChannelArguments channel_args = args;
  if (tls.enabled) {
    grpc::SslCredentialsOptions ssl;
    ssl.pem_root_certs = tls.root_certs_pem;
    ssl.pem_cert_chain = tls.cert_chain_pem;
    ssl.pem_private_key = tls.private_key_pem;
    credentials = grpc::SslCredentials(ssl);
    if (!tls.server_name.empty()) channel_args.SetSslTargetNameOverride(tls.server_name);
  }
  if (token.empty()) return grpc::CreateCustomChannel(target, credentials, channel_args);
  std::vector<std::unique_ptr<gx::ClientInterceptorFactoryInterface>> factories;
  factories.push_back(std::make_unique<BearerInterceptorFactory>(token));
  return gx::CreateCustomChannelWithInterceptors(target, credentials, channel_args,
                                                 std::move(factories));
}

absl::StatusOr<std::string> ReadTokenFile(const std::string& path, const std::string& flag) {
  std::ifstream in(path);
  if (!in) return absl::NotFoundError(absl::StrCat("cannot read ", flag, " ", path));
  std::stringstream text;
  text << in.rdbuf();
  std::string token(absl::StripAsciiWhitespace(text.str()));
  if (token.empty()) return absl::InvalidArgumentError(absl::StrCat(flag, " ", path, " is empty"));
  return token;
}

absl::Status ToAbslStatus(const grpc::Status& status) {
  if (status.ok()) return absl::OkStatus();
  // grpc::StatusCode and absl::StatusCode share the google.rpc.Code numbering.
  return absl::Status(static_cast<absl::StatusCode>(status.error_code()), status.error_message());
}

const char* HealthStatusName(HealthStatus status) {
  switch (status) {
    case HealthStatus::kServing:
      return "SERVING";
    case HealthStatus::kNotServing:
      return "NOT_SERVING";
    case HealthStatus::kServiceUnknown:
      return "SERVICE_UNKNOWN";
    case HealthStatus::kUnknown:
      break;
  }
  return "UNKNOWN";
}

RubiClient::RubiClient(ClientOptions options) : options_(std::move(options)) {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(options_.max_message_bytes);
  args.SetMaxSendMessageSize(options_.max_message_bytes);
  channel_ = MakeChannel(options_.target, args, options_.token, options_.tls);
  stub_ = v1::ActiveRecognition::NewStub(channel_);
  perception_ = v1::Perception::NewStub(channel_);
  people_ = v1::People::NewStub(channel_);
}

bool RubiClient::WaitForConnected(std::chrono::milliseconds timeout) {
  return channel_->WaitForConnected(std::chrono::system_clock::now() + timeout);
}

void RubiClient::SetDeadline(grpc::ClientContext* context) const {
  context->set_deadline(std::chrono::system_clock::now() + options_.timeout);
}

absl::StatusOr<v1::StartEpisodeResponse> RubiClient::StartEpisode(
    const v1::StartEpisodeRequest& request) {
  grpc::ClientContext ctx;
  SetDeadline(&ctx);
  v1::StartEpisodeResponse response;
  grpc::Status s = stub_->StartEpisode(&ctx, request, &response);
  if (!s.ok()) return ToAbslStatus(s);
  return response;
}

absl::StatusOr<v1::ObserveResponse> RubiClient::Observe(const v1::ObserveRequest& request) {
  grpc::ClientContext ctx;
  SetDeadline(&ctx);
  AddEpisodeAffinity(&ctx, request.episode_id());
  v1::ObserveResponse response;
  grpc::Status s = stub_->Observe(&ctx, request, &response);
  if (!s.ok()) return ToAbslStatus(s);
  return response;
}

absl::StatusOr<v1::EndEpisodeResponse> RubiClient::EndEpisode(const std::string& episode_id) {
  grpc::ClientContext ctx;
  SetDeadline(&ctx);
  AddEpisodeAffinity(&ctx, episode_id);
  v1::EndEpisodeRequest request;
  request.set_episode_id(episode_id);
  v1::EndEpisodeResponse response;
  grpc::Status s = stub_->EndEpisode(&ctx, request, &response);
  if (!s.ok()) return ToAbslStatus(s);
  return response;
}

absl::StatusOr<v1::GetModelInfoResponse> RubiClient::GetModelInfo(const std::string& model) {
  grpc::ClientContext ctx;
  SetDeadline(&ctx);
  v1::GetModelInfoRequest request;
  request.set_model(model);
  v1::GetModelInfoResponse response;
  grpc::Status s = stub_->GetModelInfo(&ctx, request, &response);
  if (!s.ok()) return ToAbslStatus(s);
  return response;
}

namespace {

void AppendVarint(uint64_t v, std::string* out) {
  while (v >= 0x80) {
    out->push_back(static_cast<char>((v & 0x7f) | 0x80));
    v >>= 7;
  }
  out->push_back(static_cast<char>(v));
}

bool ReadVarint(const std::string& in, size_t* pos, uint64_t* v) {
  *v = 0;
  for (int shift = 0; shift < 64 && *pos < in.size(); shift += 7) {
    const uint8_t byte = static_cast<uint8_t>(in[(*pos)++]);
    *v |= static_cast<uint64_t>(byte & 0x7f) << shift;
    if ((byte & 0x80) == 0) return true;
  }
  return false;
}

// HealthCheckResponse: field 1 (`status`, an enum = varint). Other fields are
// skipped by wire type, as any protobuf reader must.
absl::StatusOr<HealthStatus> ParseHealthResponse(const std::string& bytes) {
  HealthStatus status = HealthStatus::kUnknown;
  size_t pos = 0;
  while (pos < bytes.size()) {
    uint64_t key, value;
    if (!ReadVarint(bytes, &pos, &key)) break;
    const int field = static_cast<int>(key >> 3), wire = static_cast<int>(key & 7);
    if (wire == 0) {
      if (!ReadVarint(bytes, &pos, &value)) break;
      if (field == 1)
        status = value <= 3 ? static_cast<HealthStatus>(value) : HealthStatus::kUnknown;
    } else if (wire == 2) {
      if (!ReadVarint(bytes, &pos, &value) || value > bytes.size() - pos) break;
      pos += value;
    } else if (wire == 5) {
      pos += 4;
    } else if (wire == 1) {
      pos += 8;
    } else {
      break;
    }
    if (pos > bytes.size()) break;
  }
  if (pos != bytes.size()) {
    return absl::DataLossError("grpc.health.v1 response is not a valid HealthCheckResponse");
  }
  return status;
}

}  // namespace

absl::StatusOr<HealthStatus> RubiClient::Health(const std::string& service) {
  // HealthCheckRequest: field 1 (`service`, a string = length-delimited).
  std::string request_bytes;
  if (!service.empty()) {
    request_bytes.push_back(static_cast<char>((1 << 3) | 2));
    AppendVarint(service.size(), &request_bytes);
    request_bytes += service;
  }
  grpc::Slice slice(request_bytes);
  grpc::ByteBuffer request(&slice, 1);
  grpc::ByteBuffer response;
  grpc::ClientContext ctx;
  SetDeadline(&ctx);
  grpc::GenericStub generic(channel_);
  std::promise<grpc::Status> done;
  generic.UnaryCall(&ctx, "/grpc.health.v1.Health/Check", grpc::StubOptions(), &request, &response,
                    [&done](grpc::Status s) { done.set_value(std::move(s)); });
  grpc::Status s = done.get_future().get();
  if (!s.ok()) return ToAbslStatus(s);
  std::vector<grpc::Slice> slices;
  if (!response.Dump(&slices).ok()) return absl::DataLossError("unreadable health response");
  std::string bytes;
  for (const grpc::Slice& part : slices) {
    bytes.append(reinterpret_cast<const char*>(part.begin()), part.size());
  }
  return ParseHealthResponse(bytes);
}

absl::StatusOr<std::unique_ptr<EpisodeStream>> RubiClient::OpenEpisodeStream() {
  std::unique_ptr<EpisodeStream> stream(new EpisodeStream());
  stream->context_.set_deadline(std::chrono::system_clock::now() + options_.stream_timeout);
  stream->stream_ = stub_->StreamEpisode(&stream->context_);
  if (!stream->stream_) return absl::UnavailableError("could not open StreamEpisode");
  return stream;
}

EpisodeStream::~EpisodeStream() {
  if (stream_ && !finished_) {
    context_.TryCancel();
    Finish().IgnoreError();
  }
}

absl::StatusOr<v1::EpisodeStreamResponse> EpisodeStream::RoundTrip(
    const v1::EpisodeStreamRequest& request) {
  if (finished_) return absl::FailedPreconditionError("the episode stream is already closed");
  v1::EpisodeStreamResponse response;
  if (!stream_->Write(request) || !stream_->Read(&response)) {
    // The server ended the call; its status says why.
    absl::Status s = Finish();
    return s.ok() ? absl::UnavailableError("the server closed the episode stream") : s;
  }
  if (response.has_error()) {
    return absl::Status(static_cast<absl::StatusCode>(response.error().code()),
                        response.error().message());
  }
  return response;
}

absl::StatusOr<v1::StartEpisodeResponse> EpisodeStream::Start(
    const v1::StartEpisodeRequest& request) {
  v1::EpisodeStreamRequest msg;
  *msg.mutable_start() = request;
  absl::StatusOr<v1::EpisodeStreamResponse> r = RoundTrip(msg);
  if (!r.ok()) return r.status();
  if (!r->has_started()) return absl::InternalError("expected `started` in reply to `start`");
  return std::move(*r->mutable_started());
}

absl::StatusOr<v1::ObserveResponse> EpisodeStream::Observe(const v1::ObserveRequest& request) {
  v1::EpisodeStreamRequest msg;
  *msg.mutable_observe() = request;
  absl::StatusOr<v1::EpisodeStreamResponse> r = RoundTrip(msg);
  if (!r.ok()) return r.status();
  if (!r->has_observed()) return absl::InternalError("expected `observed` in reply to `observe`");
  return std::move(*r->mutable_observed());
}

absl::StatusOr<v1::EndEpisodeResponse> EpisodeStream::End() {
  v1::EpisodeStreamRequest msg;
  msg.mutable_end();
  absl::StatusOr<v1::EpisodeStreamResponse> r = RoundTrip(msg);
  if (!r.ok()) return r.status();
  if (!r->has_ended()) return absl::InternalError("expected `ended` in reply to `end`");
  v1::EndEpisodeResponse ended = std::move(*r->mutable_ended());
  if (absl::Status s = Finish(); !s.ok()) return s;
  return ended;
}

absl::Status EpisodeStream::Finish() {
  if (finished_) return final_status_;
  finished_ = true;
  stream_->WritesDone();
  // Drain anything the server still sends so Finish does not block.
  v1::EpisodeStreamResponse ignored;
  while (stream_->Read(&ignored)) {
  }
  final_status_ = ToAbslStatus(stream_->Finish());
  return final_status_;
}

namespace {

// One unary call with the client's deadline; a gRPC error keeps its code.
template <typename Stub, typename Req, typename Resp>
absl::StatusOr<Resp> Call(grpc::Status (Stub::*method)(grpc::ClientContext*, const Req&, Resp*),
                          Stub* stub, const Req& request, std::chrono::milliseconds timeout) {
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + timeout);
  Resp response;
  grpc::Status s = (stub->*method)(&ctx, request, &response);
  if (!s.ok()) return ToAbslStatus(s);
  return response;
}

}  // namespace

absl::StatusOr<v1::FrameAnalysis> RubiClient::AnalyzeFrame(const v1::Frame& frame) {
  return Call(&v1::Perception::Stub::AnalyzeFrame, perception_.get(), frame, options_.timeout);
}

absl::StatusOr<v1::Person> RubiClient::EnrollPerson(const v1::EnrollPersonRequest& request) {
  return Call(&v1::People::Stub::EnrollPerson, people_.get(), request, options_.timeout);
}

absl::StatusOr<v1::Person> RubiClient::AddImages(const v1::AddImagesRequest& request) {
  return Call(&v1::People::Stub::AddImages, people_.get(), request, options_.timeout);
}

absl::StatusOr<v1::ListPeopleResponse> RubiClient::ListPeople(const std::string& classroom_id) {
  v1::ListPeopleRequest request;
  request.set_classroom_id(classroom_id);
  return Call(&v1::People::Stub::ListPeople, people_.get(), request, options_.timeout);
}

absl::StatusOr<v1::DeletePersonResponse> RubiClient::DeletePerson(const std::string& person_id) {
  v1::DeletePersonRequest request;
  request.set_person_id(person_id);
  return Call(&v1::People::Stub::DeletePerson, people_.get(), request, options_.timeout);
}

absl::StatusOr<v1::RelabelResponse> RubiClient::Relabel(const std::string& sighting_id,
                                                        const std::string& person_id) {
  v1::RelabelRequest request;
  request.set_sighting_id(sighting_id);
  request.set_person_id(person_id);
  return Call(&v1::People::Stub::Relabel, people_.get(), request, options_.timeout);
}

}  // namespace rubi::client
