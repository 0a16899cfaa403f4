// C++ client for rubid's rubi.v1.ActiveRecognition service.
//
// RubiClient owns one grpc::Channel (with explicit max message sizes, the
// optional bearer token, ClientOptions::token, and optional TLS,
// ClientOptions::tls; client/tls_flags.h turns --tls-* flags into it) and puts
// a deadline on every call (ClientOptions::timeout; streams get
// stream_timeout for their whole life). Each wrapper returns absl::StatusOr;
// a gRPC error becomes an absl::Status with the same code and message, so
// callers can switch on e.g. absl::IsNotFound.
//
// Health() speaks grpc.health.v1.Health/Check. Debian's grpc++ ships the
// server side of the health service but no client stubs, so the call goes
// through grpc::GenericStub with the two tiny messages encoded by hand (field
// 1 of each; see rubi_client.cc).
//
// EpisodeStream drives one episode over StreamEpisode with the synchronous
// reader-writer: Start, then Observe as often as needed, then End or Finish.
// A StreamError answer becomes the returned Status; the stream stays usable.
// Behind a load balancer with several rubid replicas, Observe and EndEpisode
// send the episode id as request metadata `rubi-episode-id` (what the
// balancer routes on, docs/deployment.md); StartEpisode's answer carries it
// as a response header the balancer learns.
// RubiClient is thread-safe (share one per process); an EpisodeStream is not.
#ifndef RUBI_CLIENT_RUBI_CLIENT_H_
#define RUBI_CLIENT_RUBI_CLIENT_H_

#include <chrono>
#include <memory>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "grpcpp/grpcpp.h"
#include "rubi/v1/active_recognition.grpc.pb.h"
#include "rubi/v1/people.grpc.pb.h"
#include "rubi/v1/perception.grpc.pb.h"

namespace rubi::client {

// TLS towards rubid (docs/configuration.md, "TLS"). PEM text, not paths, so
// making a channel cannot fail; LoadTlsOptions (client/tls_flags.h) reads
// and checks the files.
struct TlsOptions {
  bool enabled = false;        // false: plaintext (every other field ignored)
  std::string root_certs_pem;  // CAs trusted for rubid's certificate; empty: gRPC's default roots
  std::string cert_chain_pem;  // client certificate for mutual TLS (with private_key_pem)
  std::string private_key_pem;
  // Name checked against rubid's certificate instead of the target's host,
  // e.g. a certificate for "rubi.school.lan" dialled as 10.0.0.5:50051.
  std::string server_name;
};

struct ClientOptions {
  std::string target = "127.0.0.1:50051";
  std::chrono::milliseconds timeout{5000};
  std::chrono::milliseconds stream_timeout{std::chrono::minutes(10)};
  int max_message_bytes = 16 * 1024 * 1024;
  // Sent on every call of the channel as `authorization: Bearer <token>`
  // (rubid's credentials, docs/configuration.md); empty sends nothing.
  std::string token;
  TlsOptions tls;
};

// A channel (TLS when tls.enabled, else plaintext) that adds `authorization:
// Bearer <token>` to every call made on it (by any stub) when `token` is
// non-empty. A client interceptor rather than call credentials, because gRPC
// refuses call credentials on an insecure channel and one mechanism serves both.
std::shared_ptr<grpc::Channel> MakeChannel(const std::string& target,
                                           const grpc::ChannelArguments& args,
                                           const std::string& token,
                                           const TlsOptions& tls = TlsOptions());

// Reads a token file (surrounding whitespace dropped); NOT_FOUND when it
// cannot be read, INVALID_ARGUMENT when it is empty. `flag` names the option
// in messages.
absl::StatusOr<std::string> ReadTokenFile(const std::string& path,
                                          const std::string& flag = "--token-file");

// Keeps the gRPC code and message.
absl::Status ToAbslStatus(const grpc::Status& status);

enum class HealthStatus { kUnknown = 0, kServing = 1, kNotServing = 2, kServiceUnknown = 3 };
const char* HealthStatusName(HealthStatus status);

class EpisodeStream {
 public:
  ~EpisodeStream();
  EpisodeStream(const EpisodeStream&) = delete;
  EpisodeStream& operator=(const EpisodeStream&) = delete;

  absl::StatusOr<v1::StartEpisodeResponse> Start(const v1::StartEpisodeRequest& request);
  absl::StatusOr<v1::ObserveResponse> Observe(const v1::ObserveRequest& request);
  // Sends `end`, reads the summary, then closes the stream.
  absl::StatusOr<v1::EndEpisodeResponse> End();
  // Half-closes and returns the call's final status (idempotent).
  absl::Status Finish();

 private:
  friend class RubiClient;
  EpisodeStream() = default;
  absl::StatusOr<v1::EpisodeStreamResponse> RoundTrip(const v1::EpisodeStreamRequest& request);

  grpc::ClientContext context_;
  std::unique_ptr<grpc::ClientReaderWriter<v1::EpisodeStreamRequest, v1::EpisodeStreamResponse>>
      stream_;
  bool finished_ = false;
  absl::Status final_status_;
};

class RubiClient {
 public:
  explicit RubiClient(ClientOptions options);

  const ClientOptions& options() const { return options_; }
  const std::shared_ptr<grpc::Channel>& channel() const { return channel_; }

  // Waits until the channel is connected or `timeout` passes.
  bool WaitForConnected(std::chrono::milliseconds timeout);

  absl::StatusOr<v1::StartEpisodeResponse> StartEpisode(const v1::StartEpisodeRequest& request);
  absl::StatusOr<v1::ObserveResponse> Observe(const v1::ObserveRequest& request);
  absl::StatusOr<v1::EndEpisodeResponse> EndEpisode(const std::string& episode_id);
  absl::StatusOr<v1::GetModelInfoResponse> GetModelInfo(const std::string& model = "");
  // `service` empty asks about the whole server.
  absl::StatusOr<HealthStatus> Health(const std::string& service = "");

  absl::StatusOr<std::unique_ptr<EpisodeStream>> OpenEpisodeStream();

  // rubi.v1.Perception / rubi.v1.People (one deadline per call, as above).
  absl::StatusOr<v1::FrameAnalysis> AnalyzeFrame(const v1::Frame& frame);
  absl::StatusOr<v1::Person> EnrollPerson(const v1::EnrollPersonRequest& request);
  absl::StatusOr<v1::Person> AddImages(const v1::AddImagesRequest& request);
  absl::StatusOr<v1::ListPeopleResponse> ListPeople(const std::string& classroom_id = "");
  absl::StatusOr<v1::DeletePersonResponse> DeletePerson(const std::string& person_id);
  absl::StatusOr<v1::RelabelResponse> Relabel(const std::string& sighting_id,
                                              const std::string& person_id);

 private:
  void SetDeadline(grpc::ClientContext* context) const;

  ClientOptions options_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::ActiveRecognition::Stub> stub_;
  std::unique_ptr<v1::Perception::Stub> perception_;
  std::unique_ptr<v1::People::Stub> people_;
};

}  // namespace rubi::client

#endif  // RUBI_CLIENT_RUBI_CLIENT_H_
