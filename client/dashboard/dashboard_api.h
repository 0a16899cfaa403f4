// Teacher dashboard back end: turns the page's HTTP requests into
// rubi.v1.Analytics / rubi.v1.Classroom calls and their answers into JSON.
//
// Contract:
// - Every endpoint answers JSON. Success: the proto answer printed by
//   protobuf's JSON printer with the .proto field names (person_id,
//   p_joint, ...), enums as names, 64-bit integers as strings, timestamps as
//   RFC 3339. Failure: {"error": "<message>", "code": "<CANONICAL_CODE>"}.
// - A malformed request (unknown or repeated query parameter, missing
//   classroom, number or time that does not parse, unknown channel or
//   weighting, a body that is not the documented JSON) is HTTP 400 and is
//   never sent to rubid. rubid's own errors map by code: INVALID_ARGUMENT
//   400, NOT_FOUND 404, FAILED_PRECONDITION 409, UNAUTHENTICATED 401,
//   PERMISSION_DENIED 403, UNAVAILABLE / DEADLINE_EXCEEDED 502, others 500.
// - The teacher's token (if any) goes on every call as gRPC metadata
//   `authorization: Bearer <token>`; a rubid with a credentials file needs
//   a teacher or admin token for People and Analytics (server/auth.h).
// - Thread-safe: httplib calls Handle from its worker threads; the stubs
//   and channel are shared.
#ifndef RUBI_CLIENT_DASHBOARD_DASHBOARD_API_H_
#define RUBI_CLIENT_DASHBOARD_DASHBOARD_API_H_

#include <chrono>
#include <map>
#include <memory>
#include <string>

#include "grpcpp/grpcpp.h"
#include "rubi/v1/analytics.grpc.pb.h"
#include "rubi/v1/classroom.grpc.pb.h"

namespace rubi::dashboard {

struct HttpReply {
  int status = 200;
  std::string body;  // JSON
};

// Query parameters as parsed by the HTTP layer; a parameter given twice is
// recorded in `repeated` so it can be refused.
struct Query {
  std::map<std::string, std::string> params;
  std::string repeated;  // first repeated name, empty if none
};

class DashboardApi {
 public:
  DashboardApi(std::shared_ptr<grpc::Channel> channel, std::string token,
               std::chrono::milliseconds timeout);

  HttpReply Activities(const Query& q) const;
  HttpReply RubiGram(const Query& q) const;
  HttpReply Preferences(const Query& q) const;
  HttpReply Timeline(const Query& q) const;
  // POST body: {"classroom": "...", "from": "...", "to": "...",
  //             "threshold": 0.95, "score": "raw_count|normalized|per_minute",
  //             "judges": [{"judge": "T1", "ranks": {"Bus Song": 3, ...}}, ...]}
  HttpReply Compare(const Query& q, const std::string& body) const;

  static HttpReply Error(int http_status, const std::string& code, const std::string& message);

 private:
  void Prepare(grpc::ClientContext* ctx) const;
  static HttpReply FromGrpc(const grpc::Status& status, const google::protobuf::Message& answer);

  std::string token_;
  std::chrono::milliseconds timeout_;
  std::unique_ptr<v1::Analytics::Stub> analytics_;
  std::unique_ptr<v1::Classroom::Stub> classroom_;
};

}  // namespace rubi::dashboard

#endif  // RUBI_CLIENT_DASHBOARD_DASHBOARD_API_H_
