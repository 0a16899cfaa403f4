#include "client/rubictl_admin.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <map>

#include "absl/time/time.h"
#include "nlohmann/json.hpp"
#include "rubi/v1/admin.grpc.pb.h"

namespace rubi::client {
namespace {

using Json = nlohmann::ordered_json;

// Parts of one export fetched at most (a part holds up to 4 MiB).
constexpr int kMaxExportParts = 100000;

int Refused(const char* what, const grpc::Status& s) {
  std::fprintf(stderr, "rubictl: %s: %s (code %d)\n", what, s.error_message().c_str(),
               static_cast<int>(s.error_code()));
  return 1;
}

void Deadline(RubiClient& client, grpc::ClientContext* ctx) {
  ctx->set_deadline(std::chrono::system_clock::now() + client.options().timeout);
}

std::string Rfc3339(const google::protobuf::Timestamp& t) {
  return absl::FormatTime(absl::RFC3339_sec,
                          absl::FromUnixSeconds(t.seconds()) + absl::Nanoseconds(t.nanos()),
                          absl::UTCTimeZone());
}

void PrintPurge(const v1::PurgeResponse& r) {
  const v1::PurgeCounts& c = r.purged();
  std::printf(
      "purged: %llu sighting(s), %llu thumbnail(s), %llu unknown-face descriptor(s), %llu "
      "person(s), %llu feature(s), %llu activity(ies), %llu presence row(s)\n",
      static_cast<unsigned long long>(c.sightings()),
      static_cast<unsigned long long>(c.thumbnails()),
      static_cast<unsigned long long>(c.unknown_faces()),
      static_cast<unsigned long long>(c.people()), static_cast<unsigned long long>(c.features()),
      static_cast<unsigned long long>(c.activities()),
      static_cast<unsigned long long>(c.presence_rows()));
  if (r.has_sightings_before()) {
    std::printf("sightings captured before %s\n", Rfc3339(r.sightings_before()).c_str());
  }
  if (r.has_thumbnails_before()) {
    std::printf("thumbnails of sightings before %s\n", Rfc3339(r.thumbnails_before()).c_str());
  }
  if (r.has_unknown_descriptors_before()) {
    std::printf("unknown-face descriptors before %s\n",
                Rfc3339(r.unknown_descriptors_before()).c_str());
  }
}

int PurgeExpired(RubiClient& client) {
  auto stub = v1::Admin::NewStub(client.channel());
  grpc::ClientContext ctx;
  Deadline(client, &ctx);
  v1::PurgeResponse resp;
  grpc::Status s = stub->PurgeExpired(&ctx, {}, &resp);
  if (!s.ok()) return Refused("PurgeExpired", s);
  PrintPurge(resp);
  return 0;
}

int PurgeClassroom(RubiClient& client, const AdminArgs& a) {
  if (!a.yes) {
    std::fprintf(stderr,
                 "rubictl: purge-classroom deletes everything stored about classroom '%s' "
                 "(people, features, sightings, activities) and cannot be undone; add --yes\n",
                 a.classroom.c_str());
    return 2;
  }
  auto stub = v1::Admin::NewStub(client.channel());
  grpc::ClientContext ctx;
  Deadline(client, &ctx);
  v1::PurgeClassroomRequest req;
  req.set_classroom_id(a.classroom);
  req.set_confirm(true);
  v1::PurgeResponse resp;
  grpc::Status s = stub->PurgeClassroom(&ctx, req, &resp);
  if (!s.ok()) return Refused("PurgeClassroom", s);
  PrintPurge(resp);
  return 0;
}

int ExportPerson(RubiClient& client, const AdminArgs& a) {
  // Children's data: a new file only its owner can read.
  const int fd = open(a.out.c_str(), O_WRONLY | O_CREAT | O_EXCL, 0600);
  if (fd < 0) {
    std::fprintf(stderr, "rubictl: cannot create -o %s: %s (it must not exist yet)\n",
                 a.out.c_str(), std::strerror(errno));
    return 2;
  }
  auto fail = [&](int code) {
    close(fd);
    unlink(a.out.c_str());
    return code;
  };
  auto stub = v1::Admin::NewStub(client.channel());
  v1::ExportPersonRequest req;
  req.set_person_id(a.person);
  Json doc;
  std::map<std::string, Json> activities;
  int parts = 0;
  for (bool complete = false; !complete; ++parts) {
    if (parts == kMaxExportParts) {
      std::fprintf(stderr, "rubictl: the export has more than %d parts\n", kMaxExportParts);
      return fail(1);
    }
    grpc::ClientContext ctx;
    Deadline(client, &ctx);
    v1::ExportPersonResponse resp;
    grpc::Status s = stub->ExportPerson(&ctx, req, &resp);
    if (!s.ok()) return fail(Refused("ExportPerson", s));
    Json part = Json::parse(resp.json(), nullptr, false);
    if (part.is_discarded() || !part.is_object()) {
      std::fprintf(stderr, "rubictl: ExportPerson returned a part that is not JSON\n");
      return fail(1);
    }
    for (auto& act : part["activities"]) activities[act.value("activity_id", "")] = act;
    if (parts == 0) {
      doc = std::move(part);
    } else {
      for (auto& sighting : part["sightings"]) doc["sightings"].push_back(std::move(sighting));
    }
    complete = resp.complete();
    req.set_after_sighting_id(resp.next_after_sighting_id());
  }
  doc["activities"] = Json::array();
  for (auto& [id, act] : activities) doc["activities"].push_back(std::move(act));
  doc["part"] = Json{{"after_sighting_id", ""}, {"complete", true}, {"next_after_sighting_id", ""}};
  const std::string text = doc.dump(2) + "\n";
  if (write(fd, text.data(), text.size()) != static_cast<ssize_t>(text.size()) || close(fd) != 0) {
    std::fprintf(stderr, "rubictl: cannot write %s: %s\n", a.out.c_str(), std::strerror(errno));
    unlink(a.out.c_str());
    return 1;
  }
  std::printf(
      "exported %s: %zu sighting(s), %zu feature(s), %zu audit entr(ies) in %d part(s) "
      "to %s (mode 0600)\n",
      a.person.c_str(), doc["sightings"].size(), doc["enrolment"]["features"].size(),
      doc["audit"].size(), parts, a.out.c_str());
  return 0;
}

int Audit(RubiClient& client, const AdminArgs& a) {
  v1::ListAuditLogRequest req;
  if (!a.since.empty()) {
    absl::Time t;
    std::string err;
    if (!absl::ParseTime(absl::RFC3339_full, a.since, &t, &err)) {
      std::fprintf(stderr, "rubictl: --since %s is not an RFC 3339 time (%s)\n", a.since.c_str(),
                   err.c_str());
      return 2;
    }
    const int64_t micros = absl::ToUnixMicros(t);
    req.mutable_since()->set_seconds(micros / 1000000);
    req.mutable_since()->set_nanos(static_cast<int32_t>(micros % 1000000) * 1000);
  }
  req.set_after_id(a.after_id);
  req.set_limit(a.limit);
  auto stub = v1::Admin::NewStub(client.channel());
  grpc::ClientContext ctx;
  Deadline(client, &ctx);
  v1::ListAuditLogResponse resp;
  grpc::Status s = stub->ListAuditLog(&ctx, req, &resp);
  if (!s.ok()) return Refused("ListAuditLog", s);
  for (const v1::AuditEntry& e : resp.entries()) {
    std::printf("%llu %s %s %s %s %s\n", static_cast<unsigned long long>(e.id()),
                Rfc3339(e.time()).c_str(), e.actor().c_str(), e.action().c_str(),
                e.target().c_str(), e.details().c_str());
  }
  if (resp.more()) {
    std::printf("(more: --after-id %llu)\n",
                static_cast<unsigned long long>(resp.entries(resp.entries_size() - 1).id()));
  }
  return 0;
}

}  // namespace

CLI::App* AddAdminCommand(CLI::App& app, AdminArgs* a) {
  CLI::App* cmd =
      app.add_subcommand("admin", "Data lifecycle: retention, purges, exports, the audit log");
  cmd->require_subcommand(1);
  a->purge_expired = cmd->add_subcommand("purge-expired", "Run the retention policy now");
  a->purge_classroom =
      cmd->add_subcommand("purge-classroom", "Delete everything stored about a classroom");
  a->purge_classroom->add_option("classroom", a->classroom, "Classroom id")->required();
  a->purge_classroom->add_flag("--yes", a->yes, "Yes, delete it (cannot be undone)");
  a->export_person =
      cmd->add_subcommand("export-person", "Everything stored about one person, as JSON");
  a->export_person->add_option("person", a->person, "Person id (p_<n>)")->required();
  a->export_person->add_option("-o,--out", a->out, "New JSON file (mode 0600)")->required();
  a->audit = cmd->add_subcommand("audit", "The audit log, oldest first");
  a->audit->add_option("--since", a->since, "Entries at or after this RFC 3339 time");
  a->audit->add_option("--after-id", a->after_id, "Entries after this id (paging)");
  a->audit->add_option("--limit", a->limit, "Entries (default 100, at most 1000)");
  return cmd;
}

int CmdAdmin(RubiClient& client, const AdminArgs& a) {
  if (a.purge_expired->parsed()) return PurgeExpired(client);
  if (a.purge_classroom->parsed()) return PurgeClassroom(client, a);
  if (a.export_person->parsed()) return ExportPerson(client, a);
  return Audit(client, a);
}

}  // namespace rubi::client
