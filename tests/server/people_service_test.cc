// rubi.v1.People against an in-process rubid: ORL enrolment (is_face_crop)
// and recognition of held-out images through AnalyzeFrame; every enrolment
// error with its code and message, nothing half-written; Relabel and
// DeletePerson (features and sightings removed, counts reported);
// enrolment persisting across a restart with a file store.
#include <cstdio>
#include <map>

#include "absl/strings/str_format.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "server/store/sqlite_store.h"
#include "tests/server/face_test_util.h"

namespace rubi::testing {
namespace {

using ::testing::HasSubstr;

bool HaveOrl() { return fs::exists(OrlDir() / "s1" / "10.pgm"); }

class PeopleTest : public SharedFaceServerTest {
 protected:
  void SetUp() override {
    SharedFaceServerTest::SetUp();
    if (!Ready()) return;
    people_ = v1::People::NewStub(Channel(server_->port()));
    perception_ = v1::Perception::NewStub(Channel(server_->port()));
  }

  grpc::Status Enroll(const v1::EnrollPersonRequest& req, v1::Person* out) {
    grpc::ClientContext ctx;
    SetDeadline(&ctx, 60);
    return people_->EnrollPerson(&ctx, req, out);
  }
  grpc::Status Analyze(const v1::Frame& frame, v1::FrameAnalysis* out) {
    grpc::ClientContext ctx;
    SetDeadline(&ctx, 30);
    return perception_->AnalyzeFrame(&ctx, frame, out);
  }
  grpc::Status Delete(const std::string& id, v1::DeletePersonResponse* out) {
    grpc::ClientContext ctx;
    SetDeadline(&ctx);
    v1::DeletePersonRequest req;
    req.set_person_id(id);
    return people_->DeletePerson(&ctx, req, out);
  }
  grpc::Status Relabel(const std::string& sighting, const std::string& person,
                       v1::RelabelResponse* out) {
    grpc::ClientContext ctx;
    SetDeadline(&ctx);
    v1::RelabelRequest req;
    req.set_sighting_id(sighting);
    req.set_person_id(person);
    return people_->Relabel(&ctx, req, out);
  }
  std::vector<v1::Person> List(const std::string& classroom) {
    grpc::ClientContext ctx;
    SetDeadline(&ctx);
    v1::ListPeopleRequest req;
    req.set_classroom_id(classroom);
    v1::ListPeopleResponse resp;
    EXPECT_TRUE(people_->ListPeople(&ctx, req, &resp).ok());
    return {resp.people().begin(), resp.people().end()};
  }

  static v1::EnrollPersonRequest OrlRequest(const std::string& classroom, int person, int first = 1,
                                            int last = 5) {
    v1::EnrollPersonRequest req;
    req.set_classroom_id(classroom);
    req.set_name(absl::StrFormat("orl-s%d", person));
    req.set_role(v1::ROLE_TODDLER);
    for (int i = first; i <= last; ++i) {
      v1::EnrollmentImage* img = req.add_images();
      *img->mutable_image() = Raw(OrlImage(person, i));
      img->set_is_face_crop(true);
    }
    return req;
  }

  std::unique_ptr<v1::People::Stub> people_;
  std::unique_ptr<v1::Perception::Stub> perception_;
};

TEST_F(PeopleTest, EnrolOrlAndRecogniseHeldOutImages) {
  if (!HaveOrl()) GTEST_SKIP() << "ORL not found under " << OrlDir() << " (RUBI_SHARED_DIR)";
  const std::vector<int> subjects = {1, 2, 3, 4, 5, 6};
  std::map<std::string, int> id_to_subject;
  for (int s : subjects) {
    v1::Person p;
    grpc::Status st = Enroll(OrlRequest("orl-room", s), &p);
    ASSERT_TRUE(st.ok()) << st.error_message();
    EXPECT_THAT(p.person_id(), ::testing::StartsWith("p_"));
    EXPECT_EQ(p.num_images(), 5u);
    EXPECT_EQ(p.classroom_id(), "orl-room");
    EXPECT_EQ(p.role(), v1::ROLE_TODDLER);
    EXPECT_GT(p.enrolled_at().seconds(), 0);
    id_to_subject[p.person_id()] = s;
  }
  EXPECT_EQ(List("orl-room").size(), subjects.size());

  int tested = 0, detected = 0, correct = 0;
  for (int s : subjects) {
    for (int i = 6; i <= 10; ++i) {
      ++tested;
      v1::FrameAnalysis out;
      ASSERT_TRUE(Analyze(MakeFrame(Raw(InCanvas(OrlImage(s, i))), "orl-room"), &out).ok());
      if (out.faces_size() != 1) continue;
      ++detected;
      const v1::Identity& id = out.faces(0).identity();
      if (id.known() && id_to_subject[id.person_id()] == s) ++correct;
      EXPECT_GT(id.threshold(), 0) << "the calibrated threshold is reported";
    }
  }
  std::printf("ORL held-out: %d/%d detected, %d/%d of those named correctly\n", detected, tested,
              correct, detected);
  // The detector must find most held-out faces, and the deep pipeline must
  // name nearly all of those it found.
  EXPECT_GE(detected, tested * 2 / 3) << detected << "/" << tested;
  EXPECT_GE(correct, detected * 9 / 10) << correct << "/" << detected;

  // A stranger (s40) is mostly rejected as unknown.
  int unknown = 0;
  for (int i = 1; i <= 10; ++i) {
    v1::FrameAnalysis out;
    ASSERT_TRUE(Analyze(MakeFrame(Raw(InCanvas(OrlImage(40, i))), "orl-room"), &out).ok());
    if (out.faces_size() == 1 && !out.faces(0).identity().known()) ++unknown;
  }
  std::printf("ORL stranger s40: %d/10 rejected as unknown\n", unknown);
  EXPECT_GE(unknown, 5);
  // Another classroom knows none of them.
  v1::FrameAnalysis other;
  ASSERT_TRUE(Analyze(MakeFrame(Raw(InCanvas(OrlImage(1, 6))), "other-room"), &other).ok());
  for (const auto& f : other.faces()) EXPECT_FALSE(f.identity().known());
}

TEST_F(PeopleTest, EnrolmentErrorsStoreNothing) {
  if (!HaveOrl()) GTEST_SKIP() << "ORL not found under " << OrlDir();
  v1::Person p;
  ASSERT_TRUE(Enroll(OrlRequest("err-room", 7), &p).ok());

  // Duplicate name in the same classroom.
  grpc::Status s = Enroll(OrlRequest("err-room", 7), &p);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::ALREADY_EXISTS);
  EXPECT_THAT(s.error_message(), HasSubstr("already enrolled in classroom \"err-room\""));
  // ... is fine in another classroom.
  EXPECT_TRUE(Enroll(OrlRequest("err-room-2", 7), &p).ok());

  // Image 2 shows no face (a flat grey picture, not a crop).
  v1::EnrollPersonRequest req = OrlRequest("err-room", 8, 1, 2);
  v1::EnrollmentImage* flat = req.add_images();
  *flat->mutable_image() = Raw(cv::Mat(240, 320, CV_8UC3, cv::Scalar(120, 120, 120)));
  s = Enroll(req, &p);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("images[2]: no face found"));

  // Image 0 shows two faces.
  cv::Mat two(200, 400, CV_8UC1, cv::Scalar(128));
  OrlImage(1, 1).copyTo(two(cv::Rect(40, 40, 92, 112)));
  OrlImage(2, 1).copyTo(two(cv::Rect(260, 40, 92, 112)));
  req = OrlRequest("err-room", 8, 1, 1);
  req.mutable_images(0)->set_is_face_crop(false);
  *req.mutable_images(0)->mutable_image() = Raw(two);
  s = Enroll(req, &p);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("images[0]: 2 faces found"));

  // An undecodable image names its index too.
  req = OrlRequest("err-room", 8, 1, 3);
  req.mutable_images(1)->mutable_image()->set_encoded("\xFF\xD8\xFF");
  s = Enroll(req, &p);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("images[1].image.encoded: JPEG is truncated"));

  // Missing fields.
  req = OrlRequest("err-room", 8);
  req.set_role(v1::ROLE_UNSPECIFIED);
  s = Enroll(req, &p);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("role 0 is not one of ROLE_TODDLER"));
  req = OrlRequest("err-room", 8);
  req.clear_images();
  s = Enroll(req, &p);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("images is empty"));

  // Nothing of s8 was stored by any of the failures.
  std::vector<v1::Person> people = List("err-room");
  ASSERT_EQ(people.size(), 1u);
  EXPECT_EQ(people[0].name(), "orl-s7");
  // The daemon still enrols.
  EXPECT_TRUE(Enroll(OrlRequest("err-room", 8), &p).ok());
  EXPECT_EQ(List("err-room").size(), 2u);
}

TEST_F(PeopleTest, UnknownIds) {
  v1::DeletePersonResponse del;
  grpc::Status s = Delete("p_999999", &del);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_THAT(s.error_message(), HasSubstr("person p_999999 is not enrolled"));
  s = Delete("bob", &del);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("person_id \"bob\" is not a person id (p_<number>)"));

  v1::RelabelResponse rel;
  s = Relabel("s_999999", "", &rel);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_THAT(s.error_message(), HasSubstr("sighting s_999999 does not exist"));

  v1::AddImagesRequest add;
  add.set_person_id("p_999999");
  *add.add_images()->mutable_image() = Raw(cv::Mat(8, 8, CV_8UC1));
  grpc::ClientContext ctx;
  SetDeadline(&ctx);
  v1::Person p;
  s = people_->AddImages(&ctx, add, &p);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND);
}

TEST_F(PeopleTest, RelabelAndDeleteRemoveSightings) {
  if (!HaveOrl()) GTEST_SKIP() << "ORL not found under " << OrlDir();
  v1::Person a, b;
  ASSERT_TRUE(Enroll(OrlRequest("del-room", 11), &a).ok());
  ASSERT_TRUE(Enroll(OrlRequest("del-room", 12), &b).ok());
  const int64_t before = *server_->data_store().CountSightings();

  std::vector<std::string> sightings;
  for (int i = 1; i <= 10 && sightings.size() < 3; ++i) {
    v1::FrameAnalysis out;
    ASSERT_TRUE(Analyze(MakeFrame(Raw(InCanvas(OrlImage(11, i))), "del-room"), &out).ok());
    if (out.faces_size() == 1) sightings.push_back(out.faces(0).sighting_id());
  }
  ASSERT_EQ(sightings.size(), 3u) << "the detector found s11's face in fewer than 3 images";
  // A teacher says all three are a; one of them first wrongly as b.
  v1::RelabelResponse rel;
  ASSERT_TRUE(Relabel(sightings[0], b.person_id(), &rel).ok());
  EXPECT_EQ(rel.person_id(), b.person_id());
  ASSERT_TRUE(Relabel(sightings[0], a.person_id(), &rel).ok());
  EXPECT_EQ(rel.previous_person_id(), b.person_id());
  EXPECT_EQ(rel.person_id(), a.person_id());
  for (const std::string& s : sightings) ASSERT_TRUE(Relabel(s, a.person_id(), &rel).ok());
  // Back to unknown and to a again.
  ASSERT_TRUE(Relabel(sightings[1], "", &rel).ok());
  EXPECT_EQ(rel.previous_person_id(), a.person_id());
  EXPECT_EQ(rel.person_id(), "");
  ASSERT_TRUE(Relabel(sightings[1], a.person_id(), &rel).ok());
  // Unknown person.
  grpc::Status s = Relabel(sightings[1], "p_999999", &rel);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_THAT(s.error_message(), HasSubstr("person p_999999 is not enrolled"));
  // A person of another classroom.
  v1::Person c;
  ASSERT_TRUE(Enroll(OrlRequest("del-room-2", 13), &c).ok());
  s = Relabel(sightings[1], c.person_id(), &rel);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("is enrolled in classroom \"del-room-2\""));

  v1::DeletePersonResponse del;
  ASSERT_TRUE(Delete(a.person_id(), &del).ok());
  EXPECT_EQ(del.features_deleted(), 5u);
  EXPECT_EQ(del.sightings_deleted(), 3u);
  EXPECT_EQ(*server_->data_store().CountSightings(), before);
  for (const std::string& sid : sightings) {
    s = Relabel(sid, "", &rel);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND) << sid;
  }
  s = Delete(a.person_id(), &del);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND);
  std::vector<v1::Person> left = List("del-room");
  ASSERT_EQ(left.size(), 1u);
  EXPECT_EQ(left[0].person_id(), b.person_id());
  // After the rebuild, a's held-out face is no longer recognised as a.
  v1::FrameAnalysis out;
  ASSERT_TRUE(Analyze(MakeFrame(Raw(InCanvas(OrlImage(11, 9))), "del-room"), &out).ok());
  for (const auto& f : out.faces()) EXPECT_NE(f.identity().person_id(), a.person_id());
  EXPECT_THAT(server_->metrics().Scrape(), HasSubstr("rubi_people_enrolled"));
}

TEST(PeoplePersistenceTest, EnrolmentSurvivesRestart) {
  RUBI_SKIP_WITHOUT_FACE_MODELS();
  if (!HaveOrl()) GTEST_SKIP() << "ORL not found under " << OrlDir();
  fs::path tmp = MakeTempDir("rubi_persist_");
  server::Config c = FaceConfig(tmp, (tmp / "rubi.db").string());
  std::string person_id;
  {
    auto server = StartFaceServer(c);
    ASSERT_NE(server, nullptr);
    auto people = v1::People::NewStub(Channel(server->port()));
    v1::EnrollPersonRequest req;
    req.set_classroom_id("persist-room");
    req.set_name("orl-s20");
    req.set_role(v1::ROLE_TEACHER);
    for (int i = 1; i <= 5; ++i) {
      auto* img = req.add_images();
      *img->mutable_image() = Raw(OrlImage(20, i));
      img->set_is_face_crop(true);
    }
    grpc::ClientContext ctx;
    SetDeadline(&ctx, 60);
    v1::Person p;
    ASSERT_TRUE(people->EnrollPerson(&ctx, req, &p).ok());
    person_id = p.person_id();
  }
  auto server = StartFaceServer(c);
  ASSERT_NE(server, nullptr);
  auto people = v1::People::NewStub(Channel(server->port()));
  grpc::ClientContext ctx;
  SetDeadline(&ctx);
  v1::ListPeopleResponse list;
  ASSERT_TRUE(people->ListPeople(&ctx, v1::ListPeopleRequest(), &list).ok());
  ASSERT_EQ(list.people_size(), 1);
  EXPECT_EQ(list.people(0).person_id(), person_id);
  EXPECT_EQ(list.people(0).name(), "orl-s20");
  EXPECT_EQ(list.people(0).role(), v1::ROLE_TEACHER);
  EXPECT_EQ(list.people(0).num_images(), 5u);
  // The restarted daemon recognises the person from the stored features.
  auto perception = v1::Perception::NewStub(Channel(server->port()));
  int known = 0;
  for (int i = 6; i <= 10; ++i) {
    grpc::ClientContext actx;
    SetDeadline(&actx, 30);
    v1::FrameAnalysis out;
    ASSERT_TRUE(
        perception
            ->AnalyzeFrame(&actx, MakeFrame(Raw(InCanvas(OrlImage(20, i))), "persist-room"), &out)
            .ok());
    if (out.faces_size() == 1 && out.faces(0).identity().person_id() == person_id) ++known;
  }
  EXPECT_GE(known, 4);
  EXPECT_EQ(server->data_store().schema_version(), server::SqliteStore::latest_schema_version());
  server.reset();
  fs::remove_all(tmp);
}

}  // namespace
}  // namespace rubi::testing
