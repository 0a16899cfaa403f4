// Naming unknown faces (docs/faces.md, "Naming unknown faces"):
//   - the store: unknown_faces rows written in their sighting's savepoint only
//     when asked, rolled back with a failing frame, removed by a relabel
//     (trigger), a sighting deletion (CASCADE) and the retention purge.
//   - rubid with faces.cluster_unknown on: two enrolled ORL people, three
//     unenrolled ones seen in several frames (one frame showing two of them);
//     ListUnknownClusters gives one-person clusters, LabelCluster names one as
//     a new person, whose fresh image is then recognised; every refusal with
//     its status code.
//   - cluster_unknown off: kept rows purged at startup, nothing stored,
//     FAILED_PRECONDITION; a robot credential is PERMISSION_DENIED.
//   - rubictl unknown list / label against the same daemon.

#include <cstdio>
#include <fstream>
#include <map>
#include <set>
#include <tuple>

#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "server/credential.h"
#include "server/store/sqlite_store.h"
#include "tests/server/face_test_util.h"

namespace rubi::testing {
namespace {

using ::testing::HasSubstr;

bool HaveOrl() { return fs::exists(OrlDir() / "s13" / "10.pgm"); }

server::SightingRecord UnknownRow(const std::string& classroom, float x, absl::Time t) {
  server::SightingRecord r;
  r.classroom = classroom;
  r.robot = "rubi-1";
  r.camera = "cam0";
  r.capture_time = t;
  r.pipeline = "deep";
  r.feature = {x, 0, 0};
  r.keep_unknown_descriptor = true;
  return r;
}

// ---- the store -------------------------------------------------------------------

TEST(UnknownFacesInTheStore, RowsFollowTheirSightings) {
  auto store = server::SqliteStore::OpenFile(":memory:");
  ASSERT_TRUE(store.ok()) << store.status();
  server::Store& s = **store;
  EXPECT_EQ(s.schema_version(), server::SqliteStore::latest_schema_version());
  const absl::Time t0 = absl::FromUnixSeconds(1700000000);
  // Without the flag nothing is kept; a known face is never kept.
  server::SightingRecord plain = UnknownRow("room", 1, t0);
  plain.keep_unknown_descriptor = false;
  auto p = s.AddPerson("room", "ann", "toddler", "deep", {{0, 0, 0}}, t0);
  ASSERT_TRUE(p.ok());
  server::SightingRecord known = UnknownRow("room", 1, t0);
  known.person_id = p->id;
  ASSERT_TRUE(s.AddSightings({plain, known}).ok());
  EXPECT_EQ(*s.CountUnknownFaces(), 0);

  // One frame of two unknown faces: both kept, sharing the frame key (the first sighting).
  auto ids = s.AddSightings({UnknownRow("room", 1, t0), UnknownRow("room", 2, t0)});
  ASSERT_TRUE(ids.ok()) << ids.status();
  auto rows = s.UnknownFaces("room", "deep", 10);
  ASSERT_TRUE(rows.ok()) << rows.status();
  ASSERT_EQ(rows->size(), 2u);
  EXPECT_EQ((*rows)[0].sighting_id, (*ids)[0]);
  EXPECT_EQ((*rows)[0].frame_key, (*ids)[0]);
  EXPECT_EQ((*rows)[1].frame_key, (*ids)[0]);
  EXPECT_EQ((*rows)[1].descriptor, (std::vector<float>{2, 0, 0}));
  EXPECT_EQ(s.UnknownFaces("room", "classic", 10)->size(), 0u);
  EXPECT_EQ(s.UnknownFaces("other", "deep", 10)->size(), 0u);
  // max_faces keeps the most recent, oldest first.
  auto recent = s.UnknownFaces("room", "deep", 1);
  ASSERT_EQ(recent->size(), 1u);
  EXPECT_EQ((*recent)[0].sighting_id, (*ids)[1]);

  // A frame whose rows fail (its person is gone) leaves no descriptor behind.
  server::SightingRecord ghost = UnknownRow("room", 3, t0);
  ghost.person_id = 999;
  auto failed = s.AddSightings({UnknownRow("room", 4, t0), ghost});
  EXPECT_EQ(failed.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(*s.CountUnknownFaces(), 2);

  // Relabelling to a person drops the row (trigger); relabelling back to unknown does not
  // bring it back.
  ASSERT_TRUE(s.Relabel((*ids)[0], p->id).ok());
  EXPECT_EQ(*s.CountUnknownFaces(), 1);
  ASSERT_TRUE(s.Relabel((*ids)[0], std::nullopt).ok());
  EXPECT_EQ(*s.CountUnknownFaces(), 1);

  // Retention: rows captured before the cutoff go, later ones stay.
  ASSERT_TRUE(s.AddSightings({UnknownRow("room", 5, t0)}).ok());
  ASSERT_TRUE(s.AddSightings({UnknownRow("room", 6, t0 + absl::Hours(48))}).ok());
  // (ids[1], kept since the frame above, goes with the one at t0.)
  EXPECT_EQ(*s.PurgeUnknownFaces(t0 + absl::Hours(24)), 2);
  EXPECT_EQ(*s.CountUnknownFaces(), 1);
  EXPECT_EQ(*s.PurgeUnknownFaces(absl::InfiniteFuture()), 1);
  EXPECT_EQ(*s.CountUnknownFaces(), 0);
}

// ---- configuration -----------------------------------------------------------------

TEST(UnknownFacesConfig, KeysParseAndAreValidated) {
  auto c = server::ParseConfigYaml("faces:\n  cluster_unknown: true\n  unknown_retention_days: 3\n",
                                   "test.yaml");
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_TRUE(c->cluster_unknown);
  EXPECT_DOUBLE_EQ(c->unknown_retention_days, 3.0);
  c->model_dirs = {"models"};  // ValidateConfig also wants an object model
  EXPECT_TRUE(server::ValidateConfig(*c).ok()) << server::ValidateConfig(*c);
  server::Config defaults;
  EXPECT_FALSE(defaults.cluster_unknown) << "off by default (biometric templates)";
  EXPECT_DOUBLE_EQ(defaults.unknown_retention_days, 14.0);

  server::Config bad = *c;
  bad.unknown_retention_days = 0;
  absl::Status s = server::ValidateConfig(bad);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(s.message()), HasSubstr("faces.unknown_retention_days"));
  bad = *c;
  bad.face_identity = "classic";
  s = server::ValidateConfig(bad);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(s.message()), HasSubstr("faces.identity: deep"));
}

// ---- rubid, faces.cluster_unknown on ------------------------------------------------

class UnknownFacesTest : public SharedFaceServerTest {
 protected:
  static void SetUpTestSuite() {
    StartSuiteServer([](server::Config& c) { c.cluster_unknown = true; });
  }
  void SetUp() override {
    SharedFaceServerTest::SetUp();
    if (!Ready()) return;
    if (!HaveOrl()) GTEST_SKIP() << "ORL not found under " << OrlDir() << " (RUBI_SHARED_DIR)";
    people_ = v1::People::NewStub(Channel(server_->port()));
    perception_ = v1::Perception::NewStub(Channel(server_->port()));
  }

  v1::FrameAnalysis Analyze(const cv::Mat& image, const std::string& classroom) {
    grpc::ClientContext ctx;
    SetDeadline(&ctx, 30);
    v1::FrameAnalysis out;
    grpc::Status st = perception_->AnalyzeFrame(&ctx, MakeFrame(Raw(image), classroom), &out);
    EXPECT_TRUE(st.ok()) << st.error_message();
    return out;
  }
  grpc::Status List(const v1::ListUnknownClustersRequest& req,
                    v1::ListUnknownClustersResponse* out) {
    grpc::ClientContext ctx;
    SetDeadline(&ctx, 30);
    return people_->ListUnknownClusters(&ctx, req, out);
  }
  grpc::Status Label(const v1::LabelClusterRequest& req, v1::LabelClusterResponse* out) {
    grpc::ClientContext ctx;
    SetDeadline(&ctx, 30);
    return people_->LabelCluster(&ctx, req, out);
  }
  std::string Enroll(const std::string& classroom, int subject) {
    v1::EnrollPersonRequest req;
    req.set_classroom_id(classroom);
    req.set_name(absl::StrFormat("orl-s%d", subject));
    req.set_role(v1::ROLE_TODDLER);
    for (int i = 1; i <= 5; ++i) {
      v1::EnrollmentImage* img = req.add_images();
      *img->mutable_image() = Raw(OrlImage(subject, i));
      img->set_is_face_crop(true);
    }
    grpc::ClientContext ctx;
    SetDeadline(&ctx, 60);
    v1::Person p;
    grpc::Status st = people_->EnrollPerson(&ctx, req, &p);
    EXPECT_TRUE(st.ok()) << st.error_message();
    return p.person_id();
  }

  std::unique_ptr<v1::People::Stub> people_;
  std::unique_ptr<v1::Perception::Stub> perception_;
};

// Two ORL crops side by side on a grey canvas: one frame, two people.
cv::Mat SideBySide(const cv::Mat& a, const cv::Mat& b) {
  cv::Mat canvas(a.rows * 3, a.cols * 6, a.type(), cv::Scalar::all(128));
  a.copyTo(canvas(cv::Rect(a.cols, a.rows, a.cols, a.rows)));
  b.copyTo(canvas(cv::Rect(a.cols * 4, a.rows, b.cols, b.rows)));
  return canvas;
}

TEST_F(UnknownFacesTest, ClusterLabelAndRecognise) {
  const std::string room = "room-u";
  const std::string p1 = Enroll(room, 1), p2 = Enroll(room, 2);
  ASSERT_FALSE(p1.empty());
  ASSERT_FALSE(p2.empty());
  const std::vector<int> unknown = {11, 12, 13};
  std::map<std::string, int> subject_of;  // sighting id -> ORL subject
  for (int s : unknown) {
    for (int i = 1; i <= 5; ++i) {
      v1::FrameAnalysis a = Analyze(InCanvas(OrlImage(s, i)), room);
      for (const auto& f : a.faces()) {
        EXPECT_FALSE(f.identity().known())
            << "s" << s << "/" << i << " taken for " << f.identity().person_id();
        if (!f.identity().known()) subject_of[f.sighting_id()] = s;
      }
    }
  }
  // One frame showing s11 and s12: their faces must land in different clusters.
  v1::FrameAnalysis pair = Analyze(SideBySide(OrlImage(11, 6), OrlImage(12, 6)), room);
  ASSERT_EQ(pair.faces_size(), 2) << "the detector must find both faces of the pair frame";
  const bool left_first = pair.faces(0).box().x() < pair.faces(1).box().x();
  subject_of[pair.faces(left_first ? 0 : 1).sighting_id()] = 11;
  subject_of[pair.faces(left_first ? 1 : 0).sighting_id()] = 12;
  ASSERT_GE(subject_of.size(), 14u) << "most unknown faces must be detected";

  v1::ListUnknownClustersRequest lreq;
  lreq.set_classroom_id(room);
  lreq.set_min_size(1);
  v1::ListUnknownClustersResponse clusters;
  grpc::Status st = List(lreq, &clusters);
  ASSERT_TRUE(st.ok()) << st.error_message();
  EXPECT_EQ(clusters.faces_considered(), subject_of.size());
  EXPECT_FLOAT_EQ(clusters.distance_threshold(), 0.5f);
  std::map<int, const v1::UnknownCluster*> largest;  // subject -> its largest cluster
  size_t members = 0;
  for (const v1::UnknownCluster& c : clusters.clusters()) {
    ASSERT_GT(c.sighting_ids_size(), 0);
    EXPECT_EQ(c.size(), static_cast<uint32_t>(c.sighting_ids_size()));
    EXPECT_EQ(c.cluster_id(), "u_" + c.sighting_ids(0)) << "named after its smallest sighting";
    EXPECT_LE(c.first_seen().seconds(), c.last_seen().seconds());
    std::set<int> subjects;
    for (const std::string& id : c.sighting_ids()) subjects.insert(subject_of.at(id));
    EXPECT_EQ(subjects.size(), 1u) << c.cluster_id() << " mixes people";
    const int s = *subjects.begin();
    if (!largest.count(s) || largest[s]->size() < c.size()) largest[s] = &c;
    members += static_cast<size_t>(c.sighting_ids_size());
  }
  EXPECT_EQ(members, subject_of.size());
  ASSERT_EQ(largest.size(), 3u);
  for (auto& [s, c] : largest) EXPECT_GE(c->size(), 4u) << "s" << s << " is split up";
  std::printf("%d unknown faces of 3 people -> %d clusters\n", clusters.faces_considered(),
              clusters.clusters_size());

  // Name s13's cluster as a new person.
  const v1::UnknownCluster& c13 = *largest[13];
  v1::LabelClusterRequest label;
  label.set_classroom_id(room);
  *label.mutable_sighting_ids() = c13.sighting_ids();
  label.mutable_new_person()->set_name("orl-s13");
  label.mutable_new_person()->set_role(v1::ROLE_TODDLER);
  const int64_t descriptors_before = *server_->data_store().CountUnknownFaces();
  v1::LabelClusterResponse labelled;
  st = Label(label, &labelled);
  ASSERT_TRUE(st.ok()) << st.error_message();
  EXPECT_TRUE(labelled.person_created());
  EXPECT_EQ(labelled.person().name(), "orl-s13");
  EXPECT_EQ(labelled.person().classroom_id(), room);
  EXPECT_EQ(labelled.sightings_relabelled(), c13.size());
  EXPECT_EQ(labelled.features_added(), std::min<uint32_t>(c13.size(), 10));
  EXPECT_EQ(labelled.person().num_images(), labelled.features_added());
  EXPECT_EQ(labelled.descriptors_deleted(), c13.size());
  EXPECT_EQ(*server_->data_store().CountUnknownFaces(),
            descriptors_before - static_cast<int64_t>(c13.size()));
  auto new_id = server::ParsePersonId(labelled.person().person_id(), "person_id");
  ASSERT_TRUE(new_id.ok());
  for (const std::string& sid : c13.sighting_ids()) {
    auto sighting = server_->data_store().GetSighting(*server::ParseSightingId(sid, "id"));
    ASSERT_TRUE(sighting.ok());
    EXPECT_EQ(sighting->person_id, *new_id) << sid;
  }
  // The cluster is gone from the list; nothing else changed.
  v1::ListUnknownClustersResponse after;
  ASSERT_TRUE(List(lreq, &after).ok());
  EXPECT_EQ(after.faces_considered(), clusters.faces_considered() - c13.size());
  for (const v1::UnknownCluster& c : after.clusters()) {
    for (const std::string& id : c.sighting_ids()) EXPECT_NE(subject_of.at(id), 13) << id;
  }
  // The semi-supervised step: a fresh image of s13 is now recognised.
  int recognised = 0;
  for (int i : {9, 10}) {
    v1::FrameAnalysis a = Analyze(InCanvas(OrlImage(13, i)), room);
    ASSERT_EQ(a.faces_size(), 1);
    recognised += a.faces(0).identity().person_id() == labelled.person().person_id();
  }
  EXPECT_EQ(recognised, 2);

  // Refusals, each with its code and the id at fault.
  v1::LabelClusterResponse r;
  st = Label(label, &r);  // already labelled (and the name is taken, but sightings come first)
  EXPECT_EQ(st.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(st.error_message(), HasSubstr(c13.sighting_ids(0)));
  EXPECT_THAT(st.error_message(), HasSubstr("already labelled"));

  const v1::UnknownCluster& c11 = *largest[11];
  v1::LabelClusterRequest bad;
  bad.set_classroom_id(room);
  bad.add_sighting_ids(c11.sighting_ids(0));
  bad.add_sighting_ids("s_99999999");
  bad.set_person_id(p1);
  st = Label(bad, &r);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_THAT(st.error_message(), HasSubstr("s_99999999"));

  bad.set_classroom_id("no-such-room");
  st = Label(bad, &r);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_THAT(st.error_message(), HasSubstr("no-such-room"));
  v1::ListUnknownClustersRequest nowhere;
  nowhere.set_classroom_id("no-such-room");
  v1::ListUnknownClustersResponse none;
  EXPECT_EQ(List(nowhere, &none).error_code(), grpc::StatusCode::NOT_FOUND);

  // A sighting of another classroom.
  v1::FrameAnalysis elsewhere = Analyze(InCanvas(OrlImage(14, 1)), "room-other");
  ASSERT_EQ(elsewhere.faces_size(), 1);
  bad.set_classroom_id(room);
  bad.clear_sighting_ids();
  bad.add_sighting_ids(elsewhere.faces(0).sighting_id());
  st = Label(bad, &r);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(st.error_message(), HasSubstr(elsewhere.faces(0).sighting_id()));
  EXPECT_THAT(st.error_message(), HasSubstr("room-other"));

  // Both or neither of person_id / new_person; a duplicate id; nothing was changed by any.
  bad.clear_sighting_ids();
  bad.add_sighting_ids(c11.sighting_ids(0));
  bad.mutable_new_person()->set_name("x");
  bad.mutable_new_person()->set_role(v1::ROLE_TODDLER);
  EXPECT_EQ(Label(bad, &r).error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  bad.clear_person_id();
  bad.clear_new_person();
  EXPECT_EQ(Label(bad, &r).error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  bad.set_person_id(p1);
  bad.add_sighting_ids(c11.sighting_ids(0));
  st = Label(bad, &r);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(st.error_message(), HasSubstr("listed twice"));
  v1::ListUnknownClustersResponse unchanged;
  ASSERT_TRUE(List(lreq, &unchanged).ok());
  EXPECT_EQ(unchanged.faces_considered(), after.faces_considered());

  // Labelling as an enrolled person adds to their features.
  v1::LabelClusterRequest to_p2;
  to_p2.set_classroom_id(room);
  *to_p2.mutable_sighting_ids() = c11.sighting_ids();
  to_p2.set_person_id(p2);
  st = Label(to_p2, &r);
  ASSERT_TRUE(st.ok()) << st.error_message();
  EXPECT_FALSE(r.person_created());
  EXPECT_EQ(r.person().person_id(), p2);
  EXPECT_EQ(r.person().num_images(), 5 + r.features_added());

  // rubictl: the remaining cluster (s12) is listed and named from the command line.
  const v1::UnknownCluster& c12 = *largest[12];
  const std::string rubictl =
      absl::StrCat(RUBICTL_PATH, " --target 127.0.0.1:", server_->port(), " --timeout 30 ");
  CommandResult cmd = RunCommand(rubictl + "unknown list --classroom " + room + " --min-size 1");
  EXPECT_EQ(cmd.exit_code, 0) << cmd.output;
  EXPECT_THAT(cmd.output,
              HasSubstr(absl::StrFormat("%d unknown face(s) clustered at distance 0.50: 1 "
                                        "cluster(s)",
                                        c12.size())));
  EXPECT_THAT(cmd.output, HasSubstr(c12.cluster_id() + " "));
  EXPECT_THAT(cmd.output, HasSubstr("sightings " + absl::StrJoin(c12.sighting_ids(), ",")));
  cmd = RunCommand(rubictl + "unknown label --classroom " + room + " --sightings " +
                   absl::StrJoin(c12.sighting_ids(), ",") + " --new-name orl-s12 --role toddler");
  EXPECT_EQ(cmd.exit_code, 0) << cmd.output;
  EXPECT_THAT(cmd.output, HasSubstr(absl::StrFormat("labelled %d sighting(s) as ", c12.size())));
  EXPECT_THAT(cmd.output, HasSubstr("(new person)"));
  cmd = RunCommand(rubictl + "unknown label --classroom " + room +
                   " --sightings s_99999999 --person " + p1);
  EXPECT_EQ(cmd.exit_code, 1) << cmd.output;
  EXPECT_THAT(cmd.output, HasSubstr("s_99999999 does not exist"));
  cmd = RunCommand(rubictl + "unknown label --classroom " + room + " --sightings s_1 --person " +
                   p1 + " --new-name x");
  EXPECT_EQ(cmd.exit_code, 2) << cmd.output;
  v1::ListUnknownClustersResponse last;
  ASSERT_TRUE(List(lreq, &last).ok());
  EXPECT_EQ(last.faces_considered(),
            subject_of.size() - largest[11]->size() - largest[12]->size() - largest[13]->size());
}

// ---- cluster_unknown off; credentials -----------------------------------------------

TEST(UnknownFacesOff, PurgedAtStartupNothingStoredFailedPrecondition) {
  RUBI_SKIP_WITHOUT_FACE_MODELS();
  const fs::path tmp = MakeTempDir("rubi_unknown_off_");
  const std::string store = (tmp / "rubi.db").string();
  auto analyze = [](server::RubidServer& server, v1::FrameAnalysis* a) {
    auto perception = v1::Perception::NewStub(Channel(server.port()));
    grpc::ClientContext ctx;
    SetDeadline(&ctx, 30);
    return perception->AnalyzeFrame(&ctx, MakeFrame(Encoded(ReadFile(DemoDir() / "sample1.jpg"))),
                                    a);
  };
  v1::FrameAnalysis a;
  {
    // A daemon with the feature on keeps the demo photo's unknown faces...
    server::Config on = FaceConfig(tmp, store);
    on.cluster_unknown = true;
    auto server = StartFaceServer(on);
    ASSERT_NE(server, nullptr);
    ASSERT_TRUE(analyze(*server, &a).ok());
    ASSERT_GT(a.faces_size(), 0);
    EXPECT_EQ(*server->data_store().CountUnknownFaces(), a.faces_size());
  }
  // ...and one started with it off deletes them and keeps no new ones.
  auto server = StartFaceServer(FaceConfig(tmp, store));
  ASSERT_NE(server, nullptr);
  EXPECT_EQ(*server->data_store().CountUnknownFaces(), 0) << "purged at startup";
  ASSERT_TRUE(analyze(*server, &a).ok());
  ASSERT_GT(a.faces_size(), 0);
  EXPECT_EQ(*server->data_store().CountUnknownFaces(), 0);
  auto people = v1::People::NewStub(Channel(server->port()));
  grpc::ClientContext lctx;
  SetDeadline(&lctx);
  v1::ListUnknownClustersRequest req;
  req.set_classroom_id("room1");
  v1::ListUnknownClustersResponse resp;
  grpc::Status st = people->ListUnknownClusters(&lctx, req, &resp);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(st.error_message(), HasSubstr("faces.cluster_unknown: true"));
  grpc::ClientContext gctx;
  SetDeadline(&gctx);
  v1::LabelClusterRequest lreq;
  lreq.set_classroom_id("room1");
  lreq.add_sighting_ids(a.faces(0).sighting_id());
  lreq.mutable_new_person()->set_name("x");
  lreq.mutable_new_person()->set_role(v1::ROLE_ADULT);
  v1::LabelClusterResponse lresp;
  EXPECT_EQ(people->LabelCluster(&gctx, lreq, &lresp).error_code(),
            grpc::StatusCode::FAILED_PRECONDITION);
  server.reset();
  fs::remove_all(tmp);
}

TEST(UnknownFacesAuth, RobotTokenIsPermissionDenied) {
  const fs::path tmp = MakeTempDir("rubi_unknown_auth_");
  const fs::path creds = tmp / "credentials.yaml";
  std::ofstream(creds) << server::CredentialEntryYaml("robot-1", server::Role::kRobot,
                                                      server::HashToken("robot-token"))
                       << server::CredentialEntryYaml("teacher-1", server::Role::kTeacher,
                                                      server::HashToken("teacher-token"));
  server::Config c = FaceConfig(tmp, ":memory:");
  c.faces_enabled = "false";  // the role check comes before anything else
  c.cluster_unknown = true;
  c.credentials_file = creds.string();
  auto server = StartFaceServer(c);
  ASSERT_NE(server, nullptr);
  auto people = v1::People::NewStub(Channel(server->port()));
  auto call = [&](const std::string& token, bool list) {
    grpc::ClientContext ctx;
    SetDeadline(&ctx);
    ctx.AddMetadata("authorization", "Bearer " + token);
    if (list) {
      v1::ListUnknownClustersRequest req;
      req.set_classroom_id("room1");
      v1::ListUnknownClustersResponse resp;
      return people->ListUnknownClusters(&ctx, req, &resp);
    }
    v1::LabelClusterRequest req;
    req.set_classroom_id("room1");
    req.add_sighting_ids("s_1");
    req.set_person_id("p_1");
    v1::LabelClusterResponse resp;
    return people->LabelCluster(&ctx, req, &resp);
  };
  for (bool list : {true, false}) {
    grpc::Status st = call("robot-token", list);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::PERMISSION_DENIED) << st.error_message();
    EXPECT_THAT(st.error_message(), HasSubstr("robot-1"));
    // A teacher gets past the check (and then hears that faces are off).
    EXPECT_EQ(call("teacher-token", list).error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  }
  server.reset();
  fs::remove_all(tmp);
}

}  // namespace
}  // namespace rubi::testing
