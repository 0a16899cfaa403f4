#include "client/rubictl_unknown.h"

#include <chrono>
#include <cstdio>

#include "absl/strings/str_join.h"
#include "absl/time/time.h"
#include "rubi/v1/people.grpc.pb.h"

namespace rubi::client {
namespace {

int Refused(const char* what, const grpc::Status& s) {
  std::fprintf(stderr, "rubictl: %s: %s (code %d)\n", what, s.error_message().c_str(),
               static_cast<int>(s.error_code()));
  return 1;
}

std::string Rfc3339(const google::protobuf::Timestamp& t) {
  return absl::FormatTime(absl::RFC3339_sec,
                          absl::FromUnixSeconds(t.seconds()) + absl::Nanoseconds(t.nanos()),
                          absl::UTCTimeZone());
}

int List(RubiClient& client, const UnknownArgs& a) {
  auto stub = v1::People::NewStub(client.channel());
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + client.options().timeout);
  v1::ListUnknownClustersRequest req;
  req.set_classroom_id(a.classroom);
  req.set_min_size(a.min_size);
  req.set_max_faces(a.max_faces);
  req.set_distance_threshold(a.threshold);
  v1::ListUnknownClustersResponse resp;
  grpc::Status s = stub->ListUnknownClusters(&ctx, req, &resp);
  if (!s.ok()) return Refused("ListUnknownClusters", s);
  std::printf("%u unknown face(s) clustered at distance %.2f: %d cluster(s)\n",
              resp.faces_considered(), resp.distance_threshold(), resp.clusters_size());
  for (const v1::UnknownCluster& c : resp.clusters()) {
    std::printf("%-12s size %-4u %s .. %s  activities [%s]\n  sightings %s\n",
                c.cluster_id().c_str(), c.size(), Rfc3339(c.first_seen()).c_str(),
                Rfc3339(c.last_seen()).c_str(), absl::StrJoin(c.activity_ids(), ",").c_str(),
                absl::StrJoin(c.sighting_ids(), ",").c_str());
  }
  return 0;
}

int Label(RubiClient& client, const UnknownArgs& a) {
  if (a.person.empty() == a.new_name.empty()) {
    std::fprintf(stderr, "rubictl: give exactly one of --person and --new-name\n");
    return 2;
  }
  v1::LabelClusterRequest req;
  req.set_classroom_id(a.classroom);
  for (const std::string& id : a.sightings) req.add_sighting_ids(id);
  if (!a.person.empty()) {
    req.set_person_id(a.person);
  } else {
    v1::Role role = v1::ROLE_UNSPECIFIED;
    if (a.role == "toddler") role = v1::ROLE_TODDLER;
    if (a.role == "adult") role = v1::ROLE_ADULT;
    if (a.role == "teacher") role = v1::ROLE_TEACHER;
    if (role == v1::ROLE_UNSPECIFIED) {
      std::fprintf(stderr, "rubictl: --role %s is not one of toddler, adult, teacher\n",
                   a.role.c_str());
      return 2;
    }
    req.mutable_new_person()->set_name(a.new_name);
    req.mutable_new_person()->set_role(role);
  }
  auto stub = v1::People::NewStub(client.channel());
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + client.options().timeout);
  v1::LabelClusterResponse resp;
  grpc::Status s = stub->LabelCluster(&ctx, req, &resp);
  if (!s.ok()) return Refused("LabelCluster", s);
  std::printf(
      "labelled %u sighting(s) as %s%s; %u feature(s) added (%u images now), %u "
      "unknown descriptor(s) deleted\n",
      resp.sightings_relabelled(), resp.person().person_id().c_str(),
      resp.person_created() ? " (new person)" : "", resp.features_added(),
      resp.person().num_images(), resp.descriptors_deleted());
  return 0;
}

}  // namespace

CLI::App* AddUnknownCommand(CLI::App& app, UnknownArgs* a) {
  CLI::App* cmd = app.add_subcommand("unknown", "Cluster and name faces nobody enrolled");
  cmd->require_subcommand(1);
  a->list = cmd->add_subcommand("list", "Clusters of the classroom's recent unknown faces");
  a->list->add_option("--classroom", a->classroom, "Classroom id")->required();
  a->list->add_option("--min-size", a->min_size, "Smallest cluster shown (default 2)");
  a->list->add_option("--max-faces", a->max_faces, "Most recent faces clustered (default 2000)");
  a->list->add_option("--threshold", a->threshold, "Merge distance (default 0.5)");
  a->label = cmd->add_subcommand("label", "Name a cluster's sightings");
  a->label->add_option("--classroom", a->classroom, "Classroom id")->required();
  a->label->add_option("--sightings", a->sightings, "Sighting ids, comma separated")
      ->required()
      ->delimiter(',');
  a->label->add_option("--person", a->person, "An enrolled person (p_<n>)");
  a->label->add_option("--new-name", a->new_name, "Enrol a new person with this name");
  a->label->add_option("--role", a->role, "Role of the new person: toddler|adult|teacher");
  return cmd;
}

int CmdUnknown(RubiClient& client, const UnknownArgs& a) {
  if (a.list->parsed()) return List(client, a);
  return Label(client, a);
}

}  // namespace rubi::client
