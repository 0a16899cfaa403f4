// The data lifecycle (docs/data-lifecycle.md): retention, PurgeClassroom,
// ExportPerson and the audit log on both store backends
// (tests/support/store_backends.h), through the store and the
// LifecycleEngine / FaceEngine with an injected clock; on SQLite, that
// DeletePerson, a relabel to unknown, PurgeClassroom and the retention purge
// leave the person's name, id string and descriptor bytes nowhere in the
// database file, its -wal and its -journal; and rubi.v1.Admin end to end
// (admin only, audit entries with the credential's name, the scheduled
// purge, metrics).
#include <algorithm>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <string>
#include <vector>

#include "absl/strings/escaping.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "rubi/v1/admin.grpc.pb.h"
#include "rubi/v1/people.grpc.pb.h"
#include "server/clock.h"
#include "server/config.h"
#include "server/credential.h"
#include "server/face_engine.h"
#include "server/lifecycle_engine.h"
#include "server/metrics.h"
#include "server/proto_time.h"
#include "server/rubid_server.h"
#include "server/store/sqlite_store.h"
#include "server/store/store.h"
#include "tests/server/inprocess_rubid.h"
#include "tests/server/rubid_test_util.h"
#include "tests/support/process_util.h"
#include "tests/support/store_backends.h"

namespace rubi::server {
namespace {

using ::testing::HasSubstr;
using Json = nlohmann::json;

// A descriptor whose 512 bytes occur nowhere else.
std::vector<float> Descriptor(int seed) {
  std::vector<float> v(128);
  for (int i = 0; i < 128; ++i) v[i] = 1000.0f + 17.0f * seed + 0.3711f * i;
  return v;
}

std::string Bytes(const std::vector<float>& v) {
  return std::string(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(float));
}

size_t Occurrences(const std::string& haystack, const std::string& needle) {
  size_t n = 0;
  for (size_t at = haystack.find(needle); at != std::string::npos;
       at = haystack.find(needle, at + 1)) {
    ++n;
  }
  return n;
}

SightingRecord Sighting(std::optional<int64_t> person, const std::string& classroom,
                        absl::Time when, std::vector<float> feature,
                        const std::string& activity = "") {
  SightingRecord r;
  r.person_id = person;
  r.classroom = classroom;
  r.robot = "robot-" + classroom;
  r.camera = "cam";
  r.activity_id = activity;
  r.capture_time = when;
  r.box = {10, 20, 30, 40};
  r.identity_confidence = 0.75f;
  r.expressions = {0.01f, 0.02f, 0.03f, 0.6f, 0.04f, 0.05f, 0.25f};
  r.pipeline = "deep";
  r.feature = std::move(feature);
  return r;
}

class LifecycleTest : public ::testing::TestWithParam<std::string> {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    auto options = testing::FreshStoreOptions(GetParam(), info->name());
    ASSERT_TRUE(options.ok()) << options.status();
    options_ = *options;
    auto s = OpenStore(options_);
    ASSERT_TRUE(s.ok()) << s.status();
    store_ = *std::move(s);
  }

  // An engine over the store with the test's clock and `retention`.
  std::unique_ptr<LifecycleEngine> Engine(RetentionOptions retention = {},
                                          size_t max_export_bytes = 4 << 20) {
    LifecycleOptions o;
    o.retention = retention;
    o.max_export_bytes = max_export_bytes;
    o.on_enrolment_changed = [this] { ++enrolment_changes_; };
    return std::make_unique<LifecycleEngine>(store_.get(), &metrics_, &clock_, o);
  }

  int64_t Raw(const std::string& sql) {
    auto n = testing::QueryRawInt(options_, sql);
    EXPECT_TRUE(n.ok()) << n.status();
    return n.ok() ? *n : -1;
  }

  std::vector<AuditEntry> Audit() {
    auto entries = store_->ListAudit(absl::InfinitePast(), 0, 1000);
    EXPECT_TRUE(entries.ok()) << entries.status();
    return entries.ok() ? *entries : std::vector<AuditEntry>{};
  }

  FakeClock clock_;
  Metrics metrics_;
  StoreOptions options_;
  std::unique_ptr<Store> store_;
  int enrolment_changes_ = 0;
  const Caller admin_{"ops-1", Role::kAdmin, {}, {}};
};

INSTANTIATE_TEST_SUITE_P(Backends, LifecycleTest,
                         ::testing::ValuesIn(testing::StoreBackendsUnderTest()),
                         [](const auto& info) { return info.param; });

TEST_P(LifecycleTest, ExportPersonHoldsEverythingStoredAboutThePerson) {
  const absl::Time t0 = clock_.Now() - absl::Hours(1);
  auto ann = store_->AddPerson("room", "Ann Example", "toddler", "deep",
                               {Descriptor(1), Descriptor(2)}, t0);
  ASSERT_TRUE(ann.ok()) << ann.status();
  auto ben = store_->AddPerson("room", "Ben Other", "toddler", "deep", {Descriptor(3)}, t0);
  ASSERT_TRUE(ben.ok()) << ben.status();
  analytics::Activity song;
  song.classroom = "room";
  song.robot = "robot-room";
  song.name = "Twinkle";
  song.kind = analytics::ActivityKind::kSong;
  song.start = t0;
  auto started = store_->StartActivity(song);
  ASSERT_TRUE(started.ok()) << started.status();
  SightingRecord with_thumb =
      Sighting(ann->id, "room", t0 + absl::Seconds(1), Descriptor(10), started->id);
  with_thumb.thumbnail = std::string("\xff\xd8 jpeg \x00 bytes", 15);
  auto ids = store_->AddSightings(
      {with_thumb, Sighting(ann->id, "room", t0 + absl::Seconds(2), Descriptor(11)),
       Sighting(ben->id, "room", t0 + absl::Seconds(3), Descriptor(12))});
  ASSERT_TRUE(ids.ok()) << ids.status();
  // Ben's sighting was Ann: a relabel the export must show.
  AuditEntry relabel =
      MakeAudit(clock_, "teacher-1", "Relabel", SightingIdString((*ids)[2]),
                absl::StrCat("from=", PersonIdString(ben->id), " to=", PersonIdString(ann->id)));
  Store::RelabelOptions ro;
  ro.audit = &relabel;
  ASSERT_TRUE(store_->Relabel((*ids)[2], ann->id, ro).ok());

  auto engine = Engine();
  v1::ExportPersonRequest req;
  req.set_person_id(PersonIdString(ann->id));
  v1::ExportPersonResponse resp;
  ASSERT_TRUE(engine->ExportPerson(admin_, req, &resp).ok());
  EXPECT_TRUE(resp.complete());
  EXPECT_EQ(resp.sightings(), 3u);
  const Json doc = Json::parse(resp.json());
  EXPECT_EQ(doc["schema"], "rubi.person-export.v1");
  EXPECT_EQ(doc["exported_by"], "ops-1");
  EXPECT_EQ(doc["person"]["name"], "Ann Example");
  EXPECT_EQ(doc["person"]["classroom_id"], "room");
  EXPECT_EQ(doc["person"]["role"], "toddler");
  EXPECT_EQ(doc["person"]["person_id"], PersonIdString(ann->id));
  ASSERT_EQ(doc["enrolment"]["features"].size(), 2u);
  EXPECT_EQ(doc["enrolment"]["features"][1]["values"].get<std::vector<float>>(), Descriptor(2));
  EXPECT_GE(doc["enrolment"]["classroom_enrolment_version"].get<int64_t>(), 2);
  ASSERT_EQ(doc["sightings"].size(), 3u);
  std::vector<std::string> sighting_ids;
  for (const auto& s : doc["sightings"]) sighting_ids.push_back(s["sighting_id"]);
  EXPECT_EQ(sighting_ids,
            (std::vector<std::string>{SightingIdString((*ids)[0]), SightingIdString((*ids)[1]),
                                      SightingIdString((*ids)[2])}));
  const Json& first = doc["sightings"][0];
  EXPECT_EQ(first["activity_id"], started->id);
  EXPECT_EQ(first["descriptor"].get<std::vector<float>>(), Descriptor(10));
  std::string thumb;
  ASSERT_TRUE(absl::Base64Unescape(first["thumbnail_jpeg_base64"].get<std::string>(), &thumb));
  EXPECT_EQ(thumb, with_thumb.thumbnail);
  EXPECT_FLOAT_EQ(first["expressions"]["joy"].get<float>(), 0.6f);
  EXPECT_FLOAT_EQ(first["box"]["width"].get<float>(), 30.0f);
  EXPECT_EQ(first["robot_id"], "robot-room");
  EXPECT_TRUE(doc["sightings"][1]["thumbnail_jpeg_base64"].is_null());
  ASSERT_EQ(doc["activities"].size(), 1u);
  EXPECT_EQ(doc["activities"][0]["name"], "Twinkle");
  EXPECT_EQ(doc["activities"][0]["kind"], "song");
  ASSERT_EQ(doc["audit"].size(), 1u);
  EXPECT_EQ(doc["audit"][0]["action"], "Relabel");
  EXPECT_EQ(doc["audit"][0]["actor"], "teacher-1");
  EXPECT_EQ(resp.json().find("Ben Other"), std::string::npos) << "another child's name leaked";

  // The export itself is audited, with the admin's credential name.
  const auto audit = Audit();
  ASSERT_FALSE(audit.empty());
  EXPECT_EQ(audit.back().action, "ExportPerson");
  EXPECT_EQ(audit.back().actor, "ops-1");
  EXPECT_EQ(audit.back().target, PersonIdString(ann->id));

  // Unknown and malformed ids.
  req.set_person_id("p_999999");
  EXPECT_EQ(engine->ExportPerson(admin_, req, &resp).code(), absl::StatusCode::kNotFound);
  req.set_person_id("ann");
  EXPECT_EQ(engine->ExportPerson(admin_, req, &resp).code(), absl::StatusCode::kInvalidArgument);
}

TEST_P(LifecycleTest, ExportPersonComesInBoundedPartsThatTogetherHoldEverySighting) {
  const absl::Time t0 = clock_.Now() - absl::Hours(1);
  auto ann = store_->AddPerson("room", "Ann", "toddler", "deep", {Descriptor(1)}, t0);
  ASSERT_TRUE(ann.ok());
  std::vector<SightingRecord> rows;
  for (int i = 0; i < 40; ++i) {
    rows.push_back(Sighting(ann->id, "room", t0 + absl::Seconds(i), Descriptor(100 + i)));
  }
  auto ids = store_->AddSightings(rows);
  ASSERT_TRUE(ids.ok());
  const size_t limit = 12000;
  auto engine = Engine({}, limit);
  v1::ExportPersonRequest req;
  req.set_person_id(PersonIdString(ann->id));
  std::vector<int64_t> seen;
  int parts = 0;
  for (bool done = false; !done; ++parts) {
    ASSERT_LT(parts, 100);
    v1::ExportPersonResponse resp;
    ASSERT_TRUE(engine->ExportPerson(admin_, req, &resp).ok());
    EXPECT_LE(resp.json().size(), limit);
    const Json doc = Json::parse(resp.json());
    for (const auto& s : doc["sightings"]) {
      int64_t id = 0;
      ASSERT_TRUE(absl::SimpleAtoi(s["sighting_id"].get<std::string>().substr(2), &id));
      seen.push_back(id);
    }
    done = resp.complete();
    req.set_after_sighting_id(resp.next_after_sighting_id());
  }
  EXPECT_GT(parts, 2);
  EXPECT_EQ(seen, *ids);
}

TEST_P(LifecycleTest, PurgeClassroomRemovesEverythingOfItAndNothingElse) {
  const absl::Time t0 = clock_.Now() - absl::Hours(2);
  std::map<std::string, int64_t> people;
  for (const std::string room : {"gone", "kept"}) {
    auto p = store_->AddPerson(room, "child of " + room, "toddler", "deep", {Descriptor(1)}, t0);
    ASSERT_TRUE(p.ok()) << p.status();
    people[room] = p->id;
    analytics::Activity a;
    a.classroom = room;
    a.robot = "robot-" + room;
    a.name = "game";
    a.kind = analytics::ActivityKind::kGame;
    a.start = t0;
    auto started = store_->StartActivity(a);
    ASSERT_TRUE(started.ok()) << started.status();
    SightingRecord unknown =
        Sighting(std::nullopt, room, t0 + absl::Seconds(2), Descriptor(3), started->id);
    unknown.keep_unknown_descriptor = true;
    ASSERT_TRUE(
        store_
            ->AddSightings(
                {Sighting(p->id, room, t0 + absl::Seconds(1), Descriptor(2), started->id), unknown})
            .ok());
  }
  auto before = [&](const std::string& table, const std::string& room) {
    return Raw(absl::StrCat("SELECT COUNT(*) FROM ", table, " WHERE classroom = '", room, "'"));
  };
  const std::vector<std::string> tables = {
      "people",        "sightings",         "activities",
      "unknown_faces", "sighting_presence", "enrolment_versions"};
  for (const auto& t : tables) ASSERT_GT(before(t, "gone"), 0) << t;  // the check can fail
  std::map<std::string, int64_t> kept_before;
  for (const auto& t : tables) kept_before[t] = before(t, "kept");

  auto engine = Engine();
  v1::PurgeClassroomRequest req;
  req.set_classroom_id("gone");
  v1::PurgeResponse resp;
  EXPECT_EQ(engine->PurgeClassroom(admin_, req, &resp).code(), absl::StatusCode::kInvalidArgument)
      << "confirm is required";
  req.set_confirm(true);
  ASSERT_TRUE(engine->PurgeClassroom(admin_, req, &resp).ok());
  EXPECT_EQ(resp.purged().people(), 1u);
  EXPECT_EQ(resp.purged().features(), 1u);
  EXPECT_EQ(resp.purged().sightings(), 2u);
  EXPECT_EQ(resp.purged().unknown_faces(), 1u);
  EXPECT_EQ(resp.purged().activities(), 1u);
  EXPECT_EQ(resp.purged().presence_rows(), 1u);
  EXPECT_EQ(enrolment_changes_, 1);
  for (const auto& t : tables) EXPECT_EQ(before(t, "gone"), 0) << t;
  EXPECT_EQ(Raw(absl::StrCat("SELECT COUNT(*) FROM features WHERE person_id = ", people["gone"])),
            0);
  EXPECT_FALSE(*store_->ClassroomKnown("gone", KnownBy::kAnyRecord));
  for (const auto& t : tables) EXPECT_EQ(before(t, "kept"), kept_before[t]) << t;
  EXPECT_EQ(store_->ListPeople("kept")->size(), 1u);
  EXPECT_EQ(store_->PresenceAggregate("kept")->size(), 1u);

  // Again: nothing is left to purge.
  EXPECT_EQ(engine->PurgeClassroom(admin_, req, &resp).code(), absl::StatusCode::kNotFound);
  req.set_classroom_id(std::string(129, 'x'));
  EXPECT_EQ(engine->PurgeClassroom(admin_, req, &resp).code(), absl::StatusCode::kInvalidArgument);

  const auto audit = Audit();
  ASSERT_EQ(audit.size(), 1u);
  EXPECT_EQ(audit[0].actor, "ops-1");
  EXPECT_EQ(audit[0].action, "PurgeClassroom");
  EXPECT_EQ(audit[0].target, "gone");
  EXPECT_THAT(audit[0].details, HasSubstr("people=1"));
  EXPECT_THAT(metrics_.Scrape(), HasSubstr("rubi_purged_rows_total{what=\"people\"} 1"));
}

TEST_P(LifecycleTest, RetentionRemovesOlderRowsAndKeepsNewerOnes) {
  const absl::Time now = clock_.Now();
  auto ann = store_->AddPerson("room", "Ann", "toddler", "deep", {Descriptor(1)}, now);
  ASSERT_TRUE(ann.ok());
  std::vector<SightingRecord> rows;
  // Ages in days: 40 and 31 expire (30-day sightings), 20 and 1 stay; the
  // thumbnails of 20 expire (10-day thumbnails); unknown descriptors older
  // than 5 days go.
  for (int age : {40, 31, 20, 1}) {
    SightingRecord r = Sighting(ann->id, "room", now - absl::Hours(24 * age), Descriptor(age));
    r.thumbnail = "jpeg-" + std::to_string(age);
    rows.push_back(r);
  }
  for (int age : {7, 2}) {
    SightingRecord u =
        Sighting(std::nullopt, "room", now - absl::Hours(24 * age), Descriptor(500 + age));
    u.keep_unknown_descriptor = true;
    rows.push_back(u);
  }
  auto ids = store_->AddSightings(rows);
  ASSERT_TRUE(ids.ok()) << ids.status();
  RetentionOptions r;
  r.sightings = absl::Hours(24 * 30);
  r.thumbnails = absl::Hours(24 * 10);
  r.unknown_descriptors = absl::Hours(24 * 5);
  r.cluster_unknown = true;
  auto engine = Engine(r);
  v1::PurgeResponse resp;
  ASSERT_TRUE(engine->PurgeExpired(admin_, {}, &resp).ok());
  EXPECT_EQ(resp.purged().sightings(), 2u);
  EXPECT_EQ(resp.purged().thumbnails(), 1u);
  EXPECT_EQ(resp.purged().unknown_faces(), 1u);
  EXPECT_EQ(absl::FromUnixSeconds(resp.sightings_before().seconds()),
            absl::FromUnixSeconds(absl::ToUnixSeconds(now - r.sightings)));
  for (int i = 0; i < 2; ++i) {
    EXPECT_EQ(store_->GetSighting((*ids)[i]).status().code(), absl::StatusCode::kNotFound) << i;
  }
  auto twenty = store_->GetSighting((*ids)[2]);
  ASSERT_TRUE(twenty.ok());
  EXPECT_TRUE(twenty->thumbnail.empty());
  EXPECT_EQ(twenty->feature, Descriptor(20));
  auto one = store_->GetSighting((*ids)[3]);
  ASSERT_TRUE(one.ok());
  EXPECT_EQ(one->thumbnail, "jpeg-1");
  auto unknown = store_->UnknownFaces("room", "deep", 100);
  ASSERT_TRUE(unknown.ok());
  ASSERT_EQ(unknown->size(), 1u);
  EXPECT_EQ((*unknown)[0].sighting_id, (*ids)[5]);
  // Exactly the same call a second later purges nothing more, and the clock
  // moving on by 11 days expires the next ones.
  ASSERT_TRUE(engine->PurgeExpired(admin_, {}, &resp).ok());
  EXPECT_EQ(resp.purged().sightings(), 0u);
  clock_.Advance(absl::Hours(24 * 11));
  ASSERT_TRUE(engine->PurgeExpired(admin_, {}, &resp).ok());
  EXPECT_EQ(resp.purged().sightings(), 1u);  // the 20-day-old one is 31 days old now
  const auto audit = Audit();
  ASSERT_EQ(audit.size(), 3u);
  EXPECT_EQ(audit[0].action, "PurgeExpired");
  EXPECT_EQ(audit[0].actor, "ops-1");
  EXPECT_THAT(audit[0].details, HasSubstr("sightings=2 thumbnails=1 unknown_faces=1"));
  // The scheduled purge audits only when it removed something.
  ASSERT_TRUE(engine->RunRetention(kRetentionActor, true).ok());
  EXPECT_EQ(Audit().size(), 3u);
  clock_.Advance(absl::Hours(24 * 30));
  ASSERT_TRUE(engine->RunRetention(kRetentionActor, true).ok());
  ASSERT_EQ(Audit().size(), 4u);
  EXPECT_EQ(Audit().back().actor, "retention");
  EXPECT_EQ(*store_->CountSightings(), 0);
}

TEST_P(LifecycleTest, RelabelToUnknownDropsTheDescriptorUnlessUnknownFacesAreKept) {
  const absl::Time t = clock_.Now();
  auto ann = store_->AddPerson("room", "Ann", "toddler", "deep", {Descriptor(1)}, t);
  ASSERT_TRUE(ann.ok());
  auto ids = store_->AddSightings(
      {Sighting(ann->id, "room", t, Descriptor(2)), Sighting(ann->id, "room", t, Descriptor(3))});
  ASSERT_TRUE(ids.ok());
  auto with_feature = [&](int64_t id) {
    return Raw(
        absl::StrCat("SELECT COUNT(*) FROM sightings WHERE feature IS NOT NULL AND id = ", id));
  };
  ASSERT_EQ(with_feature((*ids)[0]), 1);
  ASSERT_TRUE(store_->Relabel((*ids)[0], std::nullopt).ok());
  EXPECT_EQ(with_feature((*ids)[0]), 0);
  EXPECT_EQ(*store_->CountUnknownFaces(), 0);
  EXPECT_TRUE(store_->GetSighting((*ids)[0])->feature.empty());
  // Under faces.cluster_unknown the descriptor joins the unknown faces.
  Store::RelabelOptions keep;
  keep.keep_unknown_descriptor = true;
  ASSERT_TRUE(store_->Relabel((*ids)[1], std::nullopt, keep).ok());
  EXPECT_EQ(with_feature((*ids)[1]), 0);
  auto unknown = store_->UnknownFaces("room", "deep", 10);
  ASSERT_TRUE(unknown.ok());
  ASSERT_EQ(unknown->size(), 1u);
  EXPECT_EQ((*unknown)[0].descriptor, Descriptor(3));
}

TEST_P(LifecycleTest, PeopleCallsAuditTheCallerInTheirTransaction) {
  FaceEngine faces(nullptr, "faces off in this test", store_.get(), &metrics_, &clock_, {});
  const absl::Time t = clock_.Now();
  auto ann = store_->AddPerson("room", "Ann", "toddler", "deep", {Descriptor(1)}, t);
  ASSERT_TRUE(ann.ok());
  auto ids = store_->AddSightings({Sighting(ann->id, "room", t, Descriptor(2))});
  ASSERT_TRUE(ids.ok());
  const Caller teacher("teacher-7", Role::kTeacher, {"room"}, {});
  v1::RelabelRequest rel;
  rel.set_sighting_id(SightingIdString((*ids)[0]));
  v1::RelabelResponse rel_out;
  ASSERT_TRUE(faces.Relabel(teacher, rel, &rel_out).ok());
  v1::DeletePersonRequest del;
  del.set_person_id(PersonIdString(ann->id));
  v1::DeletePersonResponse del_out;
  ASSERT_TRUE(faces.DeletePerson(teacher, del, &del_out).ok());
  // A refused call writes nothing.
  EXPECT_FALSE(faces.DeletePerson(teacher, del, &del_out).ok());
  const auto audit = Audit();
  ASSERT_EQ(audit.size(), 2u);
  EXPECT_EQ(audit[0].actor, "teacher-7");
  EXPECT_EQ(audit[0].action, "Relabel");
  EXPECT_EQ(audit[0].target, SightingIdString((*ids)[0]));
  EXPECT_EQ(audit[0].details, absl::StrCat("from=", PersonIdString(ann->id), " to=unknown"));
  EXPECT_EQ(audit[0].time, t);
  EXPECT_EQ(audit[1].action, "DeletePerson");
  EXPECT_EQ(audit[1].target, PersonIdString(ann->id));
  EXPECT_EQ(audit[1].actor, "teacher-7");

  // LabelUnknownSightings names the new person in its entry.
  SightingRecord u = Sighting(std::nullopt, "room", t, Descriptor(4));
  u.keep_unknown_descriptor = true;
  auto uid = store_->AddSightings({u});
  ASSERT_TRUE(uid.ok());
  AuditEntry label = MakeAudit(clock_, "teacher-7", "LabelCluster", "", "sightings=1");
  LabelTarget target;
  target.name = "Newcomer";
  target.role = "toddler";
  auto labelled = store_->LabelUnknownSightings("room", *uid, target, "deep", 5, t, &label);
  ASSERT_TRUE(labelled.ok()) << labelled.status();
  EXPECT_EQ(Audit().back().target, PersonIdString(labelled->person.id));

  // ListAuditLog pages by id and caps its limit.
  auto engine = Engine();
  v1::ListAuditLogRequest list;
  list.set_limit(2);
  v1::ListAuditLogResponse page;
  ASSERT_TRUE(engine->ListAuditLog(admin_, list, &page).ok());
  ASSERT_EQ(page.entries_size(), 2);
  EXPECT_TRUE(page.more());
  list.set_after_id(page.entries(1).id());
  page.Clear();
  ASSERT_TRUE(engine->ListAuditLog(admin_, list, &page).ok());
  ASSERT_EQ(page.entries_size(), 1);
  EXPECT_FALSE(page.more());
  EXPECT_EQ(page.entries(0).action(), "LabelCluster");
  list.set_limit(1001);
  EXPECT_EQ(engine->ListAuditLog(admin_, list, &page).code(), absl::StatusCode::kInvalidArgument);
  list.set_limit(0);
  list.set_after_id(0);
  FromTime(t + absl::Seconds(1), list.mutable_since());
  page.Clear();
  ASSERT_TRUE(engine->ListAuditLog(admin_, list, &page).ok());
  EXPECT_EQ(page.entries_size(), 0);
}

// ---- nothing left behind (SQLite: the bytes on disk) ----

class LeftBehindTest : public ::testing::Test {
 protected:
  static constexpr char kName[] = "Zelda-Quixote-Vanderbilt";

  void SetUp() override {
    auto options = testing::FreshStoreOptions(
        "sqlite", ::testing::UnitTest::GetInstance()->current_test_info()->name());
    ASSERT_TRUE(options.ok()) << options.status();
    options_ = *options;
    auto s = OpenStore(options_);
    ASSERT_TRUE(s.ok()) << s.status();
    store_ = *std::move(s);
    // Someone else in another classroom, so the file is not empty after.
    ASSERT_TRUE(
        store_->AddPerson("other", "Someone", "adult", "deep", {Descriptor(90)}, clock_.Now())
            .ok());
    auto p = store_->AddPerson("room", kName, "toddler", "deep", {Descriptor(1)}, clock_.Now());
    ASSERT_TRUE(p.ok()) << p.status();
    person_ = p->id;
    ASSERT_LT(person_, 10) << "ids must not share a prefix with other ids in the file";
  }

  // The database, its WAL and its rollback journal (when there is one).
  std::string OnDisk() const {
    std::string all;
    for (const std::string suffix : {"", "-wal", "-journal"}) {
      const std::string f = options_.sqlite_path + suffix;
      if (std::filesystem::exists(f)) all += testing::ReadWholeFile(f);
    }
    return all;
  }

  // How often the audit log names the person (its rows are the only place
  // an id may stay: who deleted what must remain answerable).
  size_t AuditMentions() {
    auto entries = store_->ListAudit(absl::InfinitePast(), 0, 1000);
    EXPECT_TRUE(entries.ok());
    size_t n = 0;
    for (const AuditEntry& e : *entries) {
      n += Occurrences(e.target + " " + e.details, PersonIdString(person_));
    }
    return n;
  }

  void ExpectGone(const std::vector<float>& descriptor, bool name_gone) {
    const std::string disk = OnDisk();
    EXPECT_EQ(disk.find(Bytes(descriptor)), std::string::npos) << "the descriptor is on disk";
    if (name_gone) {
      EXPECT_EQ(disk.find(kName), std::string::npos) << "the name is on disk";
      EXPECT_EQ(Occurrences(disk, PersonIdString(person_)), AuditMentions())
          << "the id string is on disk outside the audit log";
    }
  }

  FakeClock clock_;
  Metrics metrics_;
  StoreOptions options_;
  std::unique_ptr<Store> store_;
  int64_t person_ = 0;
};

TEST_F(LeftBehindTest, DeletePerson) {
  FaceEngine faces(nullptr, "faces off in this test", store_.get(), &metrics_, &clock_, {});
  auto ids = store_->AddSightings({Sighting(person_, "room", clock_.Now(), Descriptor(2))});
  ASSERT_TRUE(ids.ok());
  // A relabel before, so the audit log names the person twice.
  const Caller teacher("teacher-1", Role::kTeacher, {"room"}, {});
  v1::RelabelRequest rel;
  rel.set_sighting_id(SightingIdString((*ids)[0]));
  rel.set_person_id(PersonIdString(person_));
  v1::RelabelResponse rel_out;
  ASSERT_TRUE(faces.Relabel(teacher, rel, &rel_out).ok());
  const std::string before = OnDisk();
  ASSERT_NE(before.find(kName), std::string::npos);  // the checks can fail
  ASSERT_NE(before.find(Bytes(Descriptor(2))), std::string::npos);
  ASSERT_NE(before.find(Bytes(Descriptor(1))), std::string::npos);
  v1::DeletePersonRequest del;
  del.set_person_id(PersonIdString(person_));
  v1::DeletePersonResponse out;
  ASSERT_TRUE(faces.DeletePerson(teacher, del, &out).ok());
  EXPECT_EQ(AuditMentions(), 3u);  // relabel from= and to=, the deletion's target
  ExpectGone(Descriptor(1), true);
  ExpectGone(Descriptor(2), true);
}

TEST_F(LeftBehindTest, RelabelToUnknown) {
  auto ids = store_->AddSightings({Sighting(person_, "room", clock_.Now(), Descriptor(2))});
  ASSERT_TRUE(ids.ok());
  ASSERT_NE(OnDisk().find(Bytes(Descriptor(2))), std::string::npos);
  ASSERT_TRUE(store_->Relabel((*ids)[0], std::nullopt).ok());
  ExpectGone(Descriptor(2), false);
  EXPECT_NE(OnDisk().find(Bytes(Descriptor(1))), std::string::npos) << "enrolment untouched";
}

TEST_F(LeftBehindTest, PurgeClassroom) {
  SightingRecord unknown = Sighting(std::nullopt, "room", clock_.Now(), Descriptor(3));
  unknown.keep_unknown_descriptor = true;
  ASSERT_TRUE(
      store_->AddSightings({Sighting(person_, "room", clock_.Now(), Descriptor(2)), unknown}).ok());
  ASSERT_NE(OnDisk().find(Bytes(Descriptor(3))), std::string::npos);
  LifecycleEngine engine(store_.get(), &metrics_, &clock_, {});
  v1::PurgeClassroomRequest req;
  req.set_classroom_id("room");
  req.set_confirm(true);
  v1::PurgeResponse resp;
  ASSERT_TRUE(engine.PurgeClassroom(Caller("ops", Role::kAdmin, {}, {}), req, &resp).ok());
  for (int d : {1, 2, 3}) ExpectGone(Descriptor(d), true);
  EXPECT_EQ(AuditMentions(), 0u);
  EXPECT_NE(OnDisk().find("Someone"), std::string::npos) << "the other classroom is untouched";
}

TEST_F(LeftBehindTest, RetentionPurge) {
  auto ids = store_->AddSightings(
      {Sighting(person_, "room", clock_.Now() - absl::Hours(24 * 400), Descriptor(2)),
       Sighting(person_, "room", clock_.Now() - absl::Hours(24), Descriptor(3))});
  ASSERT_TRUE(ids.ok());
  ASSERT_NE(OnDisk().find(Bytes(Descriptor(2))), std::string::npos);
  LifecycleEngine engine(store_.get(), &metrics_, &clock_, {});  // 365 days by default
  ASSERT_TRUE(engine.RunRetention(kRetentionActor, true).ok());
  ExpectGone(Descriptor(2), false);
  EXPECT_NE(OnDisk().find(Bytes(Descriptor(3))), std::string::npos) << "the newer one stays";
}

TEST(StoreDirectoryTest, ANewStoreDirectoryIsOwnerOnly) {
  const std::filesystem::path dir = testing::MakeTempDir("rubi_lifecycle_dir_");
  const std::string path = (dir / "var" / "rubi.db").string();
  {
    auto store = SqliteStore::OpenFile(path);
    ASSERT_TRUE(store.ok()) << store.status();
  }
  EXPECT_EQ(std::filesystem::status(dir / "var").permissions() & std::filesystem::perms::all,
            std::filesystem::perms::owner_all);
  EXPECT_EQ(std::filesystem::status(path).permissions() & std::filesystem::perms::all,
            std::filesystem::perms::owner_read | std::filesystem::perms::owner_write);
  std::error_code ec;
  std::filesystem::remove_all(dir, ec);
}

TEST(RetentionConfigTest, KeysParseValidateAndTheOldNameMustAgree) {
  auto c = ParseConfigYaml(
      "retention:\n  sightings_days: 0\n  thumbnail_days: 7\n  unknown_descriptor_days: 3\n"
      "  purge_interval_seconds: 60\n",
      "test.yaml");
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_EQ(c->retention_sightings_days, 0);
  EXPECT_EQ(c->retention_thumbnail_days, 7);
  EXPECT_EQ(c->unknown_retention_days, 3);
  EXPECT_EQ(c->retention_purge_interval_seconds, 60);
  EXPECT_TRUE(ValidateConfig(*c).ok());
  EXPECT_EQ(Config().retention_sightings_days, 365);
  auto both = ParseConfigYaml(
      "faces:\n  unknown_retention_days: 14\nretention:\n  unknown_descriptor_days: 3\n",
      "test.yaml");
  EXPECT_EQ(both.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(both.status().message(), HasSubstr("are one setting"));
  EXPECT_EQ(ParseConfigYaml("retention:\n  sightings_dayz: 1\n", "t").status().code(),
            absl::StatusCode::kInvalidArgument);
  Config bad;
  bad.retention_sightings_days = -1;
  EXPECT_THAT(ValidateConfig(bad).message(), HasSubstr("retention.sightings_days"));
  bad = Config();
  bad.retention_purge_interval_seconds = 0;
  EXPECT_THAT(ValidateConfig(bad).message(), HasSubstr("retention.purge_interval_seconds"));
}

// ---- rubi.v1.Admin end to end ----

class AdminServiceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = testing::MakeTempDir("rubi_admin_");
    const std::filesystem::path creds = dir_ / "credentials.yaml";
    std::ofstream(creds) << CredentialEntryYaml("robot-1", Role::kRobot, HashToken("robot-token"))
                         << CredentialEntryYaml("teacher-1", Role::kTeacher,
                                                HashToken("teacher-token"))
                         << CredentialEntryYaml("ops", Role::kAdmin, HashToken("admin-token"));
    Config c = testing::InProcessConfig();
    c.credentials_file = creds.string();
    c.retention_purge_interval_seconds = 1;
    c.retention_sightings_days = 30;
    auto models = ModelRegistry::FromModels({aor::testing::MakeSharedTestModel()});
    ASSERT_TRUE(models.ok());
    auto s = RubidServer::Start(c, *std::move(models), &clock_);
    ASSERT_TRUE(s.ok()) << s.status();
    server_ = *std::move(s);
    admin_ = v1::Admin::NewStub(grpc::CreateChannel("127.0.0.1:" + std::to_string(server_->port()),
                                                    grpc::InsecureChannelCredentials()));
  }
  void TearDown() override {
    server_.reset();
    std::error_code ec;
    std::filesystem::remove_all(dir_, ec);
  }
  static void Prepare(grpc::ClientContext* ctx, const std::string& token) {
    testing::SetDeadline(ctx);
    ctx->AddMetadata("authorization", "Bearer " + token);
  }

  FakeClock clock_;
  std::filesystem::path dir_;
  std::unique_ptr<RubidServer> server_;
  std::unique_ptr<v1::Admin::Stub> admin_;
};

TEST_F(AdminServiceTest, OnlyAdminsAreAdmittedAndTheAuditNamesTheCredential) {
  Store& store = server_->data_store();
  auto ann = store.AddPerson("room", "Ann", "toddler", "deep", {Descriptor(1)}, clock_.Now());
  ASSERT_TRUE(ann.ok());
  for (const std::string token : {"teacher-token", "robot-token"}) {
    grpc::ClientContext c1, c2, c3, c4;
    Prepare(&c1, token);
    Prepare(&c2, token);
    Prepare(&c3, token);
    Prepare(&c4, token);
    v1::PurgeResponse purge;
    v1::ExportPersonRequest exp;
    exp.set_person_id(PersonIdString(ann->id));
    v1::ExportPersonResponse exported;
    v1::PurgeClassroomRequest pc;
    pc.set_classroom_id("room");
    pc.set_confirm(true);
    v1::ListAuditLogResponse audit;
    grpc::Status s = admin_->PurgeExpired(&c1, {}, &purge);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::PERMISSION_DENIED) << token;
    EXPECT_THAT(s.error_message(), HasSubstr("needs admin"));
    EXPECT_EQ(admin_->ExportPerson(&c2, exp, &exported).error_code(),
              grpc::StatusCode::PERMISSION_DENIED);
    EXPECT_EQ(admin_->PurgeClassroom(&c3, pc, &purge).error_code(),
              grpc::StatusCode::PERMISSION_DENIED);
    EXPECT_EQ(admin_->ListAuditLog(&c4, {}, &audit).error_code(),
              grpc::StatusCode::PERMISSION_DENIED);
  }
  EXPECT_EQ(*store.CountPeople(), 1) << "a refused purge removed nothing";
  {
    grpc::ClientContext ctx;
    testing::SetDeadline(&ctx);
    v1::ListAuditLogResponse audit;
    EXPECT_EQ(admin_->ListAuditLog(&ctx, {}, &audit).error_code(),
              grpc::StatusCode::UNAUTHENTICATED);
  }
  grpc::ClientContext ctx;
  Prepare(&ctx, "admin-token");
  v1::ExportPersonRequest exp;
  exp.set_person_id(PersonIdString(ann->id));
  v1::ExportPersonResponse exported;
  ASSERT_TRUE(admin_->ExportPerson(&ctx, exp, &exported).ok());
  EXPECT_EQ(Json::parse(exported.json())["person"]["name"], "Ann");
  grpc::ClientContext ctx2;
  Prepare(&ctx2, "admin-token");
  v1::ListAuditLogResponse audit;
  ASSERT_TRUE(admin_->ListAuditLog(&ctx2, {}, &audit).ok());
  ASSERT_EQ(audit.entries_size(), 1);
  EXPECT_EQ(audit.entries(0).actor(), "ops");
  EXPECT_EQ(audit.entries(0).action(), "ExportPerson");
  EXPECT_EQ(audit.entries(0).target(), PersonIdString(ann->id));
}

TEST_F(AdminServiceTest, TheScheduledPurgeRunsAsRetention) {
  Store& store = server_->data_store();
  auto ann = store.AddPerson("room", "Ann", "toddler", "deep", {Descriptor(1)}, clock_.Now());
  ASSERT_TRUE(ann.ok());
  ASSERT_TRUE(store
                  .AddSightings({Sighting(ann->id, "room", clock_.Now() - absl::Hours(24 * 31),
                                          Descriptor(2)),
                                 Sighting(ann->id, "room", clock_.Now(), Descriptor(3))})
                  .ok());
  const absl::Time deadline = absl::Now() + absl::Seconds(10);
  while (*store.CountSightings() > 1 && absl::Now() < deadline)
    absl::SleepFor(absl::Milliseconds(50));
  EXPECT_EQ(*store.CountSightings(), 1);
  auto audit = store.ListAudit(absl::InfinitePast(), 0, 10);
  ASSERT_TRUE(audit.ok());
  ASSERT_EQ(audit->size(), 1u);
  EXPECT_EQ((*audit)[0].actor, "retention");
  EXPECT_THAT((*audit)[0].details, HasSubstr("sightings=1"));
  // The counter moves right after the purge's transaction commits.
  const std::string purged = "rubi_purged_rows_total{what=\"sightings\"} 1";
  while (server_->metrics().Scrape().find(purged) == std::string::npos && absl::Now() < deadline)
    absl::SleepFor(absl::Milliseconds(20));
  EXPECT_THAT(server_->metrics().Scrape(), HasSubstr(purged));
}

TEST_F(AdminServiceTest, RubictlAdminSubcommands) {
  Store& store = server_->data_store();
  auto ann = store.AddPerson("room", "Ann", "toddler", "deep", {Descriptor(1)}, clock_.Now());
  ASSERT_TRUE(ann.ok());
  ASSERT_TRUE(store.AddSightings({Sighting(ann->id, "room", clock_.Now(), Descriptor(2))}).ok());
  const std::filesystem::path token = dir_ / "ops.token";
  std::ofstream(token) << "admin-token\n";
  const std::string ctl = absl::StrCat(RUBICTL_PATH, " --target 127.0.0.1:", server_->port(),
                                       " --token-file ", token.string(), " admin ");
  const std::filesystem::path out = dir_ / "ann.json";
  auto r = testing::RunCommand(
      absl::StrCat(ctl, "export-person ", PersonIdString(ann->id), " -o ", out.string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("1 sighting(s)"));
  EXPECT_EQ(std::filesystem::status(out).permissions() & std::filesystem::perms::all,
            std::filesystem::perms::owner_read | std::filesystem::perms::owner_write);
  const Json doc = Json::parse(testing::ReadWholeFile(out.string()));
  EXPECT_EQ(doc["person"]["name"], "Ann");
  EXPECT_EQ(doc["sightings"][0]["descriptor"].get<std::vector<float>>(), Descriptor(2));
  // An existing file is never overwritten.
  r = testing::RunCommand(
      absl::StrCat(ctl, "export-person ", PersonIdString(ann->id), " -o ", out.string()));
  EXPECT_EQ(r.exit_code, 2) << r.output;

  r = testing::RunCommand(ctl + "purge-classroom room");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_THAT(r.output, HasSubstr("--yes"));
  EXPECT_EQ(*store.CountPeople(), 1);
  r = testing::RunCommand(ctl + "purge-classroom room --yes");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("1 person(s)"));
  EXPECT_EQ(*store.CountPeople(), 0);
  r = testing::RunCommand(ctl + "purge-classroom room --yes");
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_THAT(r.output, HasSubstr("nothing is stored about classroom"));

  r = testing::RunCommand(ctl + "purge-expired");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("sightings captured before"));

  r = testing::RunCommand(ctl + "audit");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("ops ExportPerson " + PersonIdString(ann->id)));
  EXPECT_THAT(r.output, HasSubstr("ops PurgeClassroom room"));
  EXPECT_THAT(r.output, HasSubstr("ops PurgeExpired retention"));
  r = testing::RunCommand(ctl + "audit --limit 1");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("(more: --after-id"));
  r = testing::RunCommand(ctl + "audit --since yesterday");
  EXPECT_EQ(r.exit_code, 2) << r.output;
}

}  // namespace
}  // namespace rubi::server
