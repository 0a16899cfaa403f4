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
// - Every call carries the signed-in teacher's own token (the session's,
//   client/dashboard/dashboard_session.h) as gRPC metadata
//   `authorization: Bearer <token>`; rubid checks role and classroom scope
//   (server/auth.h, server/caller.h), so a teacher scoped to room-a asking
//   for room-b gets rubid's PERMISSION_DENIED as HTTP 403. The dashboard
//   holds no credential of its own.
// - VerifyToken (sign-in) calls People.ListPeople with the token: OK, or a
//   PERMISSION_DENIED about classroom scope, signs in; UNAUTHENTICATED is 401;
//   a PERMISSION_DENIED about the role (a robot's token) is 403.
// - Thread-safe: httplib calls these from its worker threads; the stubs
//   and channel are shared.
#ifndef RUBI_CLIENT_DASHBOARD_DASHBOARD_API_H_
#define RUBI_CLIENT_DASHBOARD_DASHBOARD_API_H_

#include <chrono>
#include <map>
#include <memory>
#include <string>

#include "grpcpp/grpcpp.h"
#include "nlohmann/json.hpp"
#include "rubi/v1/analytics.grpc.pb.h"
#include "rubi/v1/classroom.grpc.pb.h"
#include "rubi/v1/people.grpc.pb.h"

namespace rubi::dashboard {

struct HttpReply {
  int status = 200;
  std::string body;  // JSON unless content_type says otherwise
  std::string content_type = "application/json";
};

// Query parameters as parsed by the HTTP layer; a parameter given twice is
// recorded in `repeated` so it can be refused.
struct Query {
  std::map<std::string, std::string> params;
  std::string repeated;  // first repeated name, empty if none
};

class DashboardApi {
 public:
  DashboardApi(std::shared_ptr<grpc::Channel> channel, std::chrono::milliseconds timeout);

  // 200 with body {} when rubid accepts `token` as a teacher's (or admin's).
  HttpReply VerifyToken(const std::string& token) const;
  HttpReply Activities(const Query& q, const std::string& token) const;
  HttpReply RubiGram(const Query& q, const std::string& token) const;
  HttpReply Preferences(const Query& q, const std::string& token) const;
  HttpReply Timeline(const Query& q, const std::string& token) const;
  // POST body: {"classroom": "...", "from": "...", "to": "...",
  //             "threshold": 0.95, "score": "raw_count|normalized|per_minute",
  //             "judges": [{"judge": "T1", "ranks": {"Bus Song": 3, ...}}, ...]}
  HttpReply Compare(const Query& q, const std::string& body, const std::string& token) const;

  // People management (docs/dashboard.md "People"). Every one is one or
  // more rubi.v1.People calls with the teacher's token.
  // GET ?classroom=  -> ListPeople.
  HttpReply People(const Query& q, const std::string& token) const;
  // POST {"classroom", "name", "role": "toddler|adult|teacher",
  //       "photos": [{"name": "file.jpg", "data": "<base64 JPEG/PNG>"}, ...]}
  // (1 to kMaxPhotos photos, each at most kMaxPhotoBytes decoded). Each photo
  // is checked by rubid: a photo rubid refuses (no face, several faces, not
  // an image - its message names the photo's index) is left out with that
  // reason and the rest are sent again, so the answer is
  // {"person": Person or null, "photos": [{"name", "ok", "reason"}...]}:
  // 200 when the person was enrolled from the photos marked ok, 400 with the
  // same body when no photo showed a single face. Other rubid errors
  // (ALREADY_EXISTS a name taken: 409) map as usual.
  HttpReply Enroll(const std::string& body, const std::string& token) const;
  // POST {"person_id", "photos": [...]} -> AddImages, photos checked as Enroll.
  HttpReply AddPhotos(const std::string& body, const std::string& token) const;
  // POST {"person_id"} -> DeletePerson.
  HttpReply DeletePerson(const std::string& body, const std::string& token) const;
  // POST {"sighting_id" or "track_id", "person_id" (empty: unknown)} ->
  // Relabel (a track: every stored sighting of it).
  HttpReply Relabel(const std::string& body, const std::string& token) const;
  // GET ?classroom=&min_size= -> ListUnknownClusters.
  HttpReply Clusters(const Query& q, const std::string& token) const;
  // POST {"classroom", "sighting_ids": [...], "person_id"} or
  //      {"classroom", "sighting_ids": [...], "new_name", "role"} -> LabelCluster.
  HttpReply LabelCluster(const std::string& body, const std::string& token) const;
  // GET ?person=&from=&to=&faces=&threshold= -> Analytics.GetPersonSummary.
  HttpReply PersonSummary(const Query& q, const std::string& token) const;
  // GET ?sighting= -> Analytics.GetFaceThumbnail; success is the JPEG
  // itself (`content_type` image/jpeg), errors JSON.
  HttpReply Thumbnail(const Query& q, const std::string& token) const;

  static constexpr size_t kMaxPhotos = 20;
  static constexpr size_t kMaxPhotoBytes = 4 * 1024 * 1024;

  static HttpReply Error(int http_status, const std::string& code, const std::string& message);

 private:
  void Prepare(grpc::ClientContext* ctx, const std::string& token) const;
  static HttpReply FromGrpc(const grpc::Status& status, const google::protobuf::Message& answer);
  // The photo-checking loop of Enroll and AddPhotos: `call` sends the
  // request with the photos still in it.
  template <typename Request, typename Call>
  HttpReply SendPhotos(const nlohmann::json& photos, Request* req, Call call) const;

  std::chrono::milliseconds timeout_;
  std::unique_ptr<v1::Analytics::Stub> analytics_;
  std::unique_ptr<v1::Classroom::Stub> classroom_;
  std::unique_ptr<v1::People::Stub> people_;
};

}  // namespace rubi::dashboard

#endif  // RUBI_CLIENT_DASHBOARD_DASHBOARD_API_H_
