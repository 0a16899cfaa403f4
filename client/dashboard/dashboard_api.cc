#include "client/dashboard/dashboard_api.h"

#include <cmath>
#include <optional>
#include <regex>
#include <set>
#include <utility>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/escaping.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/time/time.h"
#include "google/protobuf/util/json_util.h"
#include "grpcpp/support/status_code_enum.h"
#include "nlohmann/json.hpp"

namespace rubi::dashboard {
namespace {

using json = nlohmann::json;

// A validation failure that becomes HTTP 400 without calling rubid.
struct Bad {
  std::string message;
};

std::string Allowed(const std::set<std::string>& allowed) { return absl::StrJoin(allowed, ", "); }

// Unknown and repeated parameters are refused: a typo ("treshold") must not
// silently fall back to a default.
std::optional<Bad> CheckParams(const Query& q, const std::set<std::string>& allowed) {
  if (!q.repeated.empty()) {
    return Bad{absl::StrCat("query parameter '", q.repeated, "' is given more than once")};
  }
  for (const auto& [name, value] : q.params) {
    if (!allowed.count(name)) {
      return Bad{absl::StrCat("unknown query parameter '", name, "'; allowed: ", Allowed(allowed))};
    }
  }
  return std::nullopt;
}

const std::string* Get(const Query& q, const std::string& name) {
  auto it = q.params.find(name);
  return it == q.params.end() || it->second.empty() ? nullptr : &it->second;
}

std::optional<Bad> SetTime(const std::string* text, const char* field,
                           google::protobuf::Timestamp* out) {
  if (!text) return std::nullopt;
  absl::Time t;
  std::string err;
  if (!absl::ParseTime(absl::RFC3339_full, *text, &t, &err)) {
    return Bad{absl::StrCat(field, " = '", *text,
                            "' is not an RFC 3339 time (e.g. 2024-03-01T09:00:00Z): ", err)};
  }
  const int64_t s = absl::ToUnixSeconds(t);
  out->set_seconds(s);
  out->set_nanos(static_cast<int32_t>(absl::ToInt64Nanoseconds(t - absl::FromUnixSeconds(s))));
  return std::nullopt;
}

std::optional<Bad> SetCommon(const Query& q, std::string* classroom, v1::TimeRange* range) {
  const std::string* c = Get(q, "classroom");
  if (!c) return Bad{"query parameter 'classroom' is required (the classroom id)"};
  *classroom = *c;
  // mutable_*() would create an epoch-0 bound, so only touch a given one.
  if (const std::string* f = Get(q, "from")) {
    if (auto b = SetTime(f, "from", range->mutable_start_time())) return b;
  }
  if (const std::string* t = Get(q, "to")) {
    if (auto b = SetTime(t, "to", range->mutable_end_time())) return b;
  }
  return std::nullopt;
}

std::optional<Bad> ParseNumber(const std::string& text, const char* field, double* out) {
  if (!absl::SimpleAtod(text, out) || !std::isfinite(*out)) {
    return Bad{absl::StrCat(field, " = '", text, "' is not a finite number")};
  }
  return std::nullopt;
}

std::optional<Bad> ParseChannel(const std::string* text, v1::ExpressionChannel* out) {
  static const std::pair<const char*, v1::ExpressionChannel> kNames[] = {
      {"anger", v1::EXPRESSION_CHANNEL_ANGER},     {"disgust", v1::EXPRESSION_CHANNEL_DISGUST},
      {"fear", v1::EXPRESSION_CHANNEL_FEAR},       {"joy", v1::EXPRESSION_CHANNEL_JOY},
      {"sadness", v1::EXPRESSION_CHANNEL_SADNESS}, {"surprise", v1::EXPRESSION_CHANNEL_SURPRISE},
      {"neutral", v1::EXPRESSION_CHANNEL_NEUTRAL}};
  if (!text) {
    *out = v1::EXPRESSION_CHANNEL_JOY;
    return std::nullopt;
  }
  for (const auto& [name, value] : kNames) {
    if (*text == name) {
      *out = value;
      return std::nullopt;
    }
  }
  return Bad{absl::StrCat("channel = '", *text,
                          "' is not one of anger, disgust, fear, joy, sadness, surprise, neutral")};
}

int HttpStatusFor(grpc::StatusCode code) {
  switch (code) {
    case grpc::StatusCode::INVALID_ARGUMENT:
    case grpc::StatusCode::OUT_OF_RANGE:
      return 400;
    case grpc::StatusCode::NOT_FOUND:
      return 404;
    case grpc::StatusCode::FAILED_PRECONDITION:
      return 409;
    case grpc::StatusCode::UNAUTHENTICATED:
      return 401;
    case grpc::StatusCode::PERMISSION_DENIED:
      return 403;
    case grpc::StatusCode::UNAVAILABLE:
    case grpc::StatusCode::DEADLINE_EXCEEDED:
      return 502;
    default:
      return 500;
  }
}

// gRPC and absl share status code values and names.
std::string CodeName(grpc::StatusCode code) {
  return absl::StatusCodeToString(static_cast<absl::StatusCode>(code));
}

HttpReply BadRequest(const Bad& bad) {
  return DashboardApi::Error(400, "INVALID_ARGUMENT", bad.message);
}

// A POST body: a JSON object with only `allowed` keys.
std::optional<Bad> ParseBody(const std::string& body, const std::set<std::string>& allowed,
                             json* doc) {
  *doc = json::parse(body, nullptr, /*allow_exceptions=*/false);
  if (doc->is_discarded() || !doc->is_object()) return Bad{"the request body is not a JSON object"};
  for (auto it = doc->begin(); it != doc->end(); ++it) {
    if (!allowed.count(it.key())) {
      return Bad{absl::StrCat("unknown key '", it.key(), "'; allowed: ", Allowed(allowed))};
    }
  }
  return std::nullopt;
}

// A string member (absent: empty unless `required`).
std::optional<Bad> GetString(const json& doc, const char* key, bool required, std::string* out) {
  if (!doc.contains(key)) {
    if (required) return Bad{absl::StrCat("'", key, "' is required")};
    return std::nullopt;
  }
  if (!doc[key].is_string()) return Bad{absl::StrCat("'", key, "' must be a string")};
  *out = doc[key].get<std::string>();
  if (out->size() > 1024) return Bad{absl::StrCat("'", key, "' is longer than 1024 bytes")};
  if (required && out->empty()) return Bad{absl::StrCat("'", key, "' is empty")};
  return std::nullopt;
}

std::optional<Bad> ParseRole(const std::string& text, v1::Role* out) {
  if (text.empty() || text == "toddler") {
    *out = v1::ROLE_TODDLER;
  } else if (text == "adult") {
    *out = v1::ROLE_ADULT;
  } else if (text == "teacher") {
    *out = v1::ROLE_TEACHER;
  } else {
    return Bad{absl::StrCat("role = '", text, "' is not toddler, adult or teacher")};
  }
  return std::nullopt;
}

json ToJson(const google::protobuf::Message& m) {
  google::protobuf::util::JsonPrintOptions options;
  options.preserve_proto_field_names = true;
  options.always_print_primitive_fields = true;
  std::string out;
  if (!google::protobuf::util::MessageToJsonString(m, &out, options).ok()) return json();
  return json::parse(out, nullptr, false);
}

// One uploaded photo and what rubid said about it.
struct Photo {
  std::string name, bytes, reason;
  bool ok = true;
};

std::optional<Bad> DecodePhotos(const json& list, std::vector<Photo>* out) {
  if (!list.is_array() || list.empty() || list.size() > DashboardApi::kMaxPhotos) {
    return Bad{absl::StrCat("'photos' must be an array of 1 to ", DashboardApi::kMaxPhotos,
                            " {\"name\": ..., \"data\": <base64>} objects")};
  }
  for (size_t i = 0; i < list.size(); ++i) {
    const json& p = list[i];
    const std::string where = absl::StrCat("photos[", i, "]");
    if (!p.is_object() || !p.contains("data") || !p["data"].is_string()) {
      return Bad{absl::StrCat(where, " must be {\"name\": string, \"data\": base64 string}")};
    }
    Photo photo;
    if (p.contains("name") && p["name"].is_string()) photo.name = p["name"].get<std::string>();
    if (photo.name.size() > 200) photo.name.resize(200);
    if (photo.name.empty()) photo.name = absl::StrCat("photo ", i + 1);
    const std::string& data = p["data"].get_ref<const std::string&>();
    if (data.size() > DashboardApi::kMaxPhotoBytes / 3 * 4 + 8 ||
        !absl::Base64Unescape(data, &photo.bytes)) {
      photo.ok = false;
      photo.reason = data.size() > DashboardApi::kMaxPhotoBytes / 3 * 4 + 8
                         ? absl::StrCat("larger than ", DashboardApi::kMaxPhotoBytes >> 20,
                                        " MiB; use a smaller photo")
                         : "the upload is not base64 (the page sends it so; try again)";
    } else if (photo.bytes.empty()) {
      photo.ok = false;
      photo.reason = "the file is empty";
    }
    out->push_back(std::move(photo));
  }
  return std::nullopt;
}

json PhotosJson(const std::vector<Photo>& photos) {
  json out = json::array();
  for (const Photo& p : photos)
    out.push_back({{"name", p.name}, {"ok", p.ok}, {"reason", p.reason}});
  return out;
}

}  // namespace

DashboardApi::DashboardApi(std::shared_ptr<grpc::Channel> channel,
                           std::chrono::milliseconds timeout)
    : timeout_(timeout),
      analytics_(v1::Analytics::NewStub(channel)),
      classroom_(v1::Classroom::NewStub(channel)),
      people_(v1::People::NewStub(channel)) {}

HttpReply DashboardApi::Error(int http_status, const std::string& code,
                              const std::string& message) {
  return {http_status, json{{"error", message}, {"code", code}}.dump()};
}

void DashboardApi::Prepare(grpc::ClientContext* ctx, const std::string& token) const {
  ctx->set_deadline(std::chrono::system_clock::now() + timeout_);
  if (!token.empty()) ctx->AddMetadata("authorization", "Bearer " + token);
}

HttpReply DashboardApi::VerifyToken(const std::string& token) const {
  // gRPC metadata values must be printable ASCII; refuse anything else here
  // rather than let the channel fail the call.
  if (token.empty() || token.size() > 4096) {
    return Error(400, "INVALID_ARGUMENT", "the token must be 1 to 4096 characters");
  }
  for (char c : token) {
    if (c < 0x21 || c > 0x7e) {
      return Error(400, "INVALID_ARGUMENT",
                   "the token has a character that is not printable ASCII (a token from "
                   "'rubictl credential new' is hex)");
    }
  }
  v1::ListPeopleRequest req;  // every classroom the credential may see
  v1::ListPeopleResponse resp;
  grpc::ClientContext ctx;
  Prepare(&ctx, token);
  const grpc::Status s = people_->ListPeople(&ctx, req, &resp);
  if (s.ok()) return {200, "{}"};
  if (s.error_code() == grpc::StatusCode::UNAUTHENTICATED) {
    return Error(401, "UNAUTHENTICATED", "rubid does not accept this token: " + s.error_message());
  }
  if (s.error_code() == grpc::StatusCode::PERMISSION_DENIED) {
    // ListPeople without a classroom lists the caller's own classrooms, so a
    // denial here is about the role (a robot's token), never about scope.
    return Error(403, "PERMISSION_DENIED",
                 "this credential may not use the dashboard (it needs a teacher or admin "
                 "token): " +
                     s.error_message());
  }
  return FromGrpc(s, resp);
}

HttpReply DashboardApi::FromGrpc(const grpc::Status& status,
                                 const google::protobuf::Message& answer) {
  if (!status.ok()) {
    return Error(HttpStatusFor(status.error_code()), CodeName(status.error_code()),
                 status.error_message());
  }
  google::protobuf::util::JsonPrintOptions options;
  options.preserve_proto_field_names = true;
  options.always_print_primitive_fields = true;
  std::string out;
  auto s = google::protobuf::util::MessageToJsonString(answer, &out, options);
  if (!s.ok()) return Error(500, "INTERNAL", "could not print the answer as JSON");
  return {200, out};
}

HttpReply DashboardApi::Activities(const Query& q, const std::string& token) const {
  if (auto b = CheckParams(q, {"classroom", "from", "to", "name"})) return BadRequest(*b);
  v1::ListActivitiesRequest req;
  if (auto b = SetCommon(q, req.mutable_classroom_id(), req.mutable_range())) {
    return BadRequest(*b);
  }
  if (const std::string* n = Get(q, "name")) req.set_name(*n);
  grpc::ClientContext ctx;
  Prepare(&ctx, token);
  v1::ListActivitiesResponse resp;
  return FromGrpc(classroom_->ListActivities(&ctx, req, &resp), resp);
}

HttpReply DashboardApi::RubiGram(const Query& q, const std::string& token) const {
  if (auto b = CheckParams(q, {"classroom", "from", "to", "weighting", "min_support"})) {
    return BadRequest(*b);
  }
  v1::GetRubiGramRequest req;
  if (auto b = SetCommon(q, req.mutable_classroom_id(), req.mutable_range())) {
    return BadRequest(*b);
  }
  if (const std::string* w = Get(q, "weighting")) {
    if (*w == "intervals") {
      req.set_weighting(v1::RUBIGRAM_WEIGHTING_INTERVALS);
    } else if (*w == "seconds") {
      req.set_weighting(v1::RUBIGRAM_WEIGHTING_SECONDS);
    } else {
      return BadRequest({absl::StrCat("weighting = '", *w, "' is not intervals or seconds")});
    }
  }
  if (const std::string* m = Get(q, "min_support")) {
    uint32_t v = 0;
    if (!absl::SimpleAtoi(*m, &v) || v > 1000000) {
      return BadRequest(
          {absl::StrCat("min_support = '", *m, "' is not an integer in [0, 1000000]")});
    }
    req.set_min_support(v);
  }
  grpc::ClientContext ctx;
  Prepare(&ctx, token);
  v1::RubiGram resp;
  return FromGrpc(analytics_->GetRubiGram(&ctx, req, &resp), resp);
}

HttpReply DashboardApi::Preferences(const Query& q, const std::string& token) const {
  if (auto b = CheckParams(q, {"classroom", "from", "to", "channel", "threshold"})) {
    return BadRequest(*b);
  }
  v1::GetActivityPreferencesRequest req;
  if (auto b = SetCommon(q, req.mutable_classroom_id(), req.mutable_range())) {
    return BadRequest(*b);
  }
  v1::ExpressionChannel channel;
  if (auto b = ParseChannel(Get(q, "channel"), &channel)) return BadRequest(*b);
  req.set_channel(channel);
  if (const std::string* t = Get(q, "threshold")) {
    double v = 0;
    if (auto b = ParseNumber(*t, "threshold", &v)) return BadRequest(*b);
    req.set_threshold(v);
  }
  grpc::ClientContext ctx;
  Prepare(&ctx, token);
  v1::ActivityPreferences resp;
  return FromGrpc(analytics_->GetActivityPreferences(&ctx, req, &resp), resp);
}

HttpReply DashboardApi::Timeline(const Query& q, const std::string& token) const {
  if (auto b = CheckParams(q, {"classroom", "from", "to", "activity", "channel", "bin"})) {
    return BadRequest(*b);
  }
  v1::GetExpressionTimelineRequest req;
  if (auto b = SetCommon(q, req.mutable_classroom_id(), req.mutable_range())) {
    return BadRequest(*b);
  }
  const std::string* a = Get(q, "activity");
  if (!a) return BadRequest({"query parameter 'activity' is required (the activity name)"});
  req.set_activity_name(*a);
  v1::ExpressionChannel channel;
  if (auto b = ParseChannel(Get(q, "channel"), &channel)) return BadRequest(*b);
  req.set_channel(channel);
  double bin = 5.0;
  if (const std::string* t = Get(q, "bin")) {
    if (auto b = ParseNumber(*t, "bin", &bin)) return BadRequest(*b);
  }
  req.set_bin_width_seconds(bin);
  grpc::ClientContext ctx;
  Prepare(&ctx, token);
  v1::ExpressionTimeline resp;
  return FromGrpc(analytics_->GetExpressionTimeline(&ctx, req, &resp), resp);
}

template <typename Request, typename Call>
HttpReply DashboardApi::SendPhotos(const json& list, Request* req, Call call) const {
  std::vector<Photo> photos;
  if (auto b = DecodePhotos(list, &photos)) return BadRequest(*b);
  // rubid checks the images in order and names the first it refuses
  // ("images[i]..."): leave that one out with rubid's reason and send the
  // rest again, until rubid accepts them all or none is left.
  static const std::regex kIndex(R"(^images\[(\d+)\](\.image)?:?\s*)");
  for (size_t round = 0; round <= photos.size(); ++round) {
    req->clear_images();
    std::vector<size_t> sent;
    for (size_t i = 0; i < photos.size(); ++i) {
      if (!photos[i].ok) continue;
      req->add_images()->mutable_image()->set_encoded(photos[i].bytes);
      sent.push_back(i);
    }
    if (sent.empty()) {
      return {400,
              json{{"error", "no photo showed exactly one face; each photo's reason is listed"},
                   {"code", "INVALID_ARGUMENT"},
                   {"person", nullptr},
                   {"photos", PhotosJson(photos)}}
                  .dump()};
    }
    grpc::ClientContext ctx;
    v1::Person person;
    const grpc::Status s = call(&ctx, *req, &person);
    if (s.ok()) {
      return {200, json{{"person", ToJson(person)}, {"photos", PhotosJson(photos)}}.dump()};
    }
    std::smatch m;
    const std::string& message = s.error_message();
    size_t index = 0;
    if (s.error_code() != grpc::StatusCode::INVALID_ARGUMENT ||
        !std::regex_search(message, m, kIndex) || !absl::SimpleAtoi(m[1].str(), &index) ||
        index >= sent.size()) {
      return FromGrpc(s, person);
    }
    photos[sent[index]].ok = false;
    photos[sent[index]].reason = message.substr(m.length(0));
  }
  return Error(500, "INTERNAL", "rubid kept refusing photos");
}

HttpReply DashboardApi::Compare(const Query&, const std::string& body,
                                const std::string& token) const {
  json doc = json::parse(body, nullptr, /*allow_exceptions=*/false);
  if (doc.is_discarded() || !doc.is_object()) {
    return BadRequest({"the request body is not a JSON object"});
  }
  static const std::set<std::string> kKeys = {"classroom", "from",  "to",
                                              "threshold", "score", "judges"};
  Query as_query;
  for (auto it = doc.begin(); it != doc.end(); ++it) {
    if (!kKeys.count(it.key())) {
      return BadRequest({absl::StrCat("unknown key '", it.key(), "'; allowed: ", Allowed(kKeys))});
    }
    if ((it.key() == "classroom" || it.key() == "from" || it.key() == "to")) {
      if (!it.value().is_string()) return BadRequest({absl::StrCat(it.key(), " must be a string")});
      as_query.params[it.key()] = it.value().get<std::string>();
    }
  }
  v1::CompareWithRatingsRequest req;
  if (auto b = SetCommon(as_query, req.mutable_classroom_id(), req.mutable_range())) {
    return BadRequest(*b);
  }
  if (doc.contains("threshold")) {
    if (!doc["threshold"].is_number()) return BadRequest({"threshold must be a number"});
    req.set_threshold(doc["threshold"].get<double>());
  }
  if (doc.contains("score")) {
    const json& s = doc["score"];
    const std::string v = s.is_string() ? s.get<std::string>() : "";
    if (v == "raw_count") {
      req.set_score(v1::PREFERENCE_SCORE_RAW_COUNT);
    } else if (v == "normalized") {
      req.set_score(v1::PREFERENCE_SCORE_NORMALIZED);
    } else if (v == "per_minute") {
      req.set_score(v1::PREFERENCE_SCORE_PER_MINUTE);
    } else {
      return BadRequest({absl::StrCat("score = ", s.dump(),
                                      " is not \"raw_count\", \"normalized\" or \"per_minute\"")});
    }
  }
  if (!doc.contains("judges") || !doc["judges"].is_array() || doc["judges"].empty()) {
    return BadRequest({"judges must be a non-empty array of {\"judge\": name, \"ranks\": {...}}"});
  }
  size_t index = 0;
  for (const json& j : doc["judges"]) {
    const std::string where = absl::StrCat("judges[", index++, "]");
    if (!j.is_object() || !j.contains("judge") || !j["judge"].is_string() || !j.contains("ranks") ||
        !j["ranks"].is_object()) {
      return BadRequest(
          {absl::StrCat(where, " must be {\"judge\": string, \"ranks\": {activity: rank}}")});
    }
    v1::JudgeRanking* out = req.add_judges();
    out->set_judge(j["judge"].get<std::string>());
    for (auto it = j["ranks"].begin(); it != j["ranks"].end(); ++it) {
      if (!it.value().is_number()) {
        return BadRequest({absl::StrCat(where, ".ranks[\"", it.key(), "\"] = ", it.value().dump(),
                                        " is not a number")});
      }
      (*out->mutable_ranks())[it.key()] = it.value().get<double>();
    }
  }
  grpc::ClientContext ctx;
  Prepare(&ctx, token);
  v1::RatingsComparison resp;
  return FromGrpc(analytics_->CompareWithRatings(&ctx, req, &resp), resp);
}

HttpReply DashboardApi::People(const Query& q, const std::string& token) const {
  if (auto b = CheckParams(q, {"classroom"})) return BadRequest(*b);
  const std::string* c = Get(q, "classroom");
  if (!c) return BadRequest({"query parameter 'classroom' is required (the classroom id)"});
  v1::ListPeopleRequest req;
  req.set_classroom_id(*c);
  grpc::ClientContext ctx;
  Prepare(&ctx, token);
  v1::ListPeopleResponse resp;
  return FromGrpc(people_->ListPeople(&ctx, req, &resp), resp);
}

HttpReply DashboardApi::Enroll(const std::string& body, const std::string& token) const {
  json doc;
  if (auto b = ParseBody(body, {"classroom", "name", "role", "photos"}, &doc)) {
    return BadRequest(*b);
  }
  v1::EnrollPersonRequest req;
  std::string role;
  if (auto b = GetString(doc, "classroom", true, req.mutable_classroom_id())) return BadRequest(*b);
  if (auto b = GetString(doc, "name", true, req.mutable_name())) return BadRequest(*b);
  if (auto b = GetString(doc, "role", false, &role)) return BadRequest(*b);
  v1::Role r;
  if (auto b = ParseRole(role, &r)) return BadRequest(*b);
  req.set_role(r);
  if (!doc.contains("photos")) return BadRequest({"'photos' is required"});
  return SendPhotos(
      doc["photos"], &req,
      [&](grpc::ClientContext* ctx, const v1::EnrollPersonRequest& rq, v1::Person* out) {
        Prepare(ctx, token);
        return people_->EnrollPerson(ctx, rq, out);
      });
}

HttpReply DashboardApi::AddPhotos(const std::string& body, const std::string& token) const {
  json doc;
  if (auto b = ParseBody(body, {"person_id", "photos"}, &doc)) return BadRequest(*b);
  v1::AddImagesRequest req;
  if (auto b = GetString(doc, "person_id", true, req.mutable_person_id())) return BadRequest(*b);
  if (!doc.contains("photos")) return BadRequest({"'photos' is required"});
  return SendPhotos(doc["photos"], &req,
                    [&](grpc::ClientContext* ctx, const v1::AddImagesRequest& rq, v1::Person* out) {
                      Prepare(ctx, token);
                      return people_->AddImages(ctx, rq, out);
                    });
}

HttpReply DashboardApi::DeletePerson(const std::string& body, const std::string& token) const {
  json doc;
  if (auto b = ParseBody(body, {"person_id"}, &doc)) return BadRequest(*b);
  v1::DeletePersonRequest req;
  if (auto b = GetString(doc, "person_id", true, req.mutable_person_id())) return BadRequest(*b);
  grpc::ClientContext ctx;
  Prepare(&ctx, token);
  v1::DeletePersonResponse resp;
  return FromGrpc(people_->DeletePerson(&ctx, req, &resp), resp);
}

HttpReply DashboardApi::Relabel(const std::string& body, const std::string& token) const {
  json doc;
  if (auto b = ParseBody(body, {"sighting_id", "track_id", "person_id"}, &doc)) {
    return BadRequest(*b);
  }
  v1::RelabelRequest req;
  if (auto b = GetString(doc, "sighting_id", false, req.mutable_sighting_id())) {
    return BadRequest(*b);
  }
  if (auto b = GetString(doc, "track_id", false, req.mutable_track_id())) return BadRequest(*b);
  if (req.sighting_id().empty() == req.track_id().empty()) {
    return BadRequest({"give exactly one of 'sighting_id' (s_<n>) and 'track_id' (t_<n>)"});
  }
  if (auto b = GetString(doc, "person_id", false, req.mutable_person_id())) return BadRequest(*b);
  grpc::ClientContext ctx;
  Prepare(&ctx, token);
  v1::RelabelResponse resp;
  return FromGrpc(people_->Relabel(&ctx, req, &resp), resp);
}

HttpReply DashboardApi::Clusters(const Query& q, const std::string& token) const {
  if (auto b = CheckParams(q, {"classroom", "min_size"})) return BadRequest(*b);
  const std::string* c = Get(q, "classroom");
  if (!c) return BadRequest({"query parameter 'classroom' is required (the classroom id)"});
  v1::ListUnknownClustersRequest req;
  req.set_classroom_id(*c);
  if (const std::string* m = Get(q, "min_size")) {
    uint32_t v = 0;
    if (!absl::SimpleAtoi(*m, &v) || v < 1 || v > 5000) {
      return BadRequest({absl::StrCat("min_size = '", *m, "' is not an integer in [1, 5000]")});
    }
    req.set_min_size(v);
  }
  grpc::ClientContext ctx;
  Prepare(&ctx, token);
  v1::ListUnknownClustersResponse resp;
  return FromGrpc(people_->ListUnknownClusters(&ctx, req, &resp), resp);
}

HttpReply DashboardApi::LabelCluster(const std::string& body, const std::string& token) const {
  json doc;
  if (auto b =
          ParseBody(body, {"classroom", "sighting_ids", "person_id", "new_name", "role"}, &doc)) {
    return BadRequest(*b);
  }
  v1::LabelClusterRequest req;
  if (auto b = GetString(doc, "classroom", true, req.mutable_classroom_id())) return BadRequest(*b);
  std::string new_name, role;
  if (auto b = GetString(doc, "person_id", false, req.mutable_person_id())) return BadRequest(*b);
  if (auto b = GetString(doc, "new_name", false, &new_name)) return BadRequest(*b);
  if (auto b = GetString(doc, "role", false, &role)) return BadRequest(*b);
  if (req.person_id().empty() == new_name.empty()) {
    return BadRequest({"give exactly one of 'person_id' (an enrolled person) and 'new_name'"});
  }
  if (!new_name.empty()) {
    v1::Role r;
    if (auto b = ParseRole(role, &r)) return BadRequest(*b);
    req.mutable_new_person()->set_name(new_name);
    req.mutable_new_person()->set_role(r);
  }
  const json* ids = doc.contains("sighting_ids") ? &doc["sighting_ids"] : nullptr;
  if (!ids || !ids->is_array() || ids->empty() || ids->size() > 5000) {
    return BadRequest({"'sighting_ids' must be an array of 1 to 5000 sighting ids"});
  }
  for (const json& id : *ids) {
    if (!id.is_string()) return BadRequest({"every sighting id must be a string (\"s_<n>\")"});
    req.add_sighting_ids(id.get<std::string>());
  }
  grpc::ClientContext ctx;
  Prepare(&ctx, token);
  v1::LabelClusterResponse resp;
  return FromGrpc(people_->LabelCluster(&ctx, req, &resp), resp);
}

HttpReply DashboardApi::PersonSummary(const Query& q, const std::string& token) const {
  if (auto b = CheckParams(q, {"person", "from", "to", "faces", "threshold"})) {
    return BadRequest(*b);
  }
  const std::string* person = Get(q, "person");
  if (!person) return BadRequest({"query parameter 'person' is required (a person id, p_<n>)"});
  v1::GetPersonSummaryRequest req;
  req.set_person_id(*person);
  Query with_classroom = q;
  with_classroom.params["classroom"] = "-";
  std::string unused;
  if (auto b = SetCommon(with_classroom, &unused, req.mutable_range())) return BadRequest(*b);
  if (const std::string* f = Get(q, "faces")) {
    uint32_t v = 0;
    if (!absl::SimpleAtoi(*f, &v) || v > 20) {
      return BadRequest({absl::StrCat("faces = '", *f, "' is not an integer in [0, 20]")});
    }
    req.set_faces(v);
  }
  if (const std::string* t = Get(q, "threshold")) {
    double v = 0;
    if (auto b = ParseNumber(*t, "threshold", &v)) return BadRequest(*b);
    req.set_threshold(v);
  }
  grpc::ClientContext ctx;
  Prepare(&ctx, token);
  v1::PersonSummary resp;
  return FromGrpc(analytics_->GetPersonSummary(&ctx, req, &resp), resp);
}

HttpReply DashboardApi::Thumbnail(const Query& q, const std::string& token) const {
  if (auto b = CheckParams(q, {"sighting"})) return BadRequest(*b);
  const std::string* sighting = Get(q, "sighting");
  if (!sighting) return BadRequest({"query parameter 'sighting' is required (s_<n>)"});
  v1::GetFaceThumbnailRequest req;
  req.set_sighting_id(*sighting);
  grpc::ClientContext ctx;
  Prepare(&ctx, token);
  v1::FaceThumbnail resp;
  const grpc::Status s = analytics_->GetFaceThumbnail(&ctx, req, &resp);
  if (!s.ok()) return FromGrpc(s, resp);
  return {200, resp.jpeg(), "image/jpeg"};
}

}  // namespace rubi::dashboard
