// The open-set goal through the API (issue 14, item 6), against an in-process rubid on
// 127.0.0.1:0 with its default identity pipeline: People.EnrollPerson enrols the report split of
// rubi-faces-openset (docs/faces-results.md, "Open set" - subjects never used to tune the
// calibration), Perception.AnalyzeFrame is asked about held-out images of the enrolled people
// and about strangers, and the test requires >= 90% of the strangers' faces rejected (unknown)
// and <= 5% of the enrolled people's faces falsely rejected, on ORL and on Yale. Also: every face
// carries an age/gender estimate (the default faces.age_gender: all), and adults are estimated
// as adults on most of them.
//
// Needs the face-api weights (scripts/fetch-face-models.sh) and ORL + Yale under
// ${RUBI_SHARED_DIR}/data/faces; skips with a message otherwise.
#include <cstdio>
#include <string>
#include <vector>

#include "gtest/gtest.h"
#include "tests/server/face_test_util.h"

namespace rubi::testing {
namespace {

fs::path YaleDir() { return fs::path(RUBI_SHARED_DIR) / "data/faces/yale/png"; }

cv::Mat YaleImage(int subject, const std::string& condition) {
  char name[64];
  std::snprintf(name, sizeof(name), "subject%02d.%s.png", subject, condition.c_str());
  return cv::imread((YaleDir() / name).string(), cv::IMREAD_GRAYSCALE);
}

const std::vector<std::string> kYaleEnrol = {"normal", "glasses", "noglasses"};
const std::vector<std::string> kYaleTest = {"centerlight", "happy",  "leftlight", "rightlight",
                                            "sad",         "sleepy", "surprised", "wink"};

struct Tally {
  int genuine = 0, falsely_rejected = 0, misnamed = 0, genuine_no_face = 0;
  int strangers = 0, strangers_rejected = 0, strangers_no_face = 0;
  int faces = 0, with_age = 0, adults = 0;
};

class OpenSetApiTest : public SharedFaceServerTest {
 protected:
  void SetUp() override {
    SharedFaceServerTest::SetUp();
    if (!Ready()) return;
    if (!fs::exists(OrlDir() / "s40/10.pgm") || !fs::exists(YaleDir() / "subject15.wink.png")) {
      GTEST_SKIP() << "ORL or Yale missing under " << RUBI_SHARED_DIR
                   << "/data/faces (the shared data folder)";
    }
    people_ = v1::People::NewStub(Channel(server_->port()));
    perception_ = v1::Perception::NewStub(Channel(server_->port()));
  }

  // Enrols `images` as one person, each image on its own (an image the pipeline refuses - no
  // face, two faces - is left out, as a teacher would drop it). Returns the person id.
  std::string Enrol(const std::string& classroom, const std::string& name,
                    const std::vector<cv::Mat>& images, bool crops) {
    std::string id;
    for (const cv::Mat& img : images) {
      v1::EnrollmentImage e;
      *e.mutable_image() = Raw(img);
      e.set_is_face_crop(crops);
      grpc::ClientContext ctx;
      SetDeadline(&ctx, 60);
      v1::Person person;
      grpc::Status s;
      if (id.empty()) {
        v1::EnrollPersonRequest req;
        req.set_classroom_id(classroom);
        req.set_name(name);
        req.set_role(v1::ROLE_TODDLER);
        *req.add_images() = e;
        s = people_->EnrollPerson(&ctx, req, &person);
      } else {
        v1::AddImagesRequest req;
        req.set_person_id(id);
        *req.add_images() = e;
        s = people_->AddImages(&ctx, req, &person);
      }
      if (s.ok()) {
        id = person.person_id();
      } else {
        EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << s.error_message();
      }
    }
    return id;
  }

  // The largest face of the frame (faces come largest first), or nullopt.
  std::optional<v1::FaceAnalysis> Largest(const std::string& classroom, const cv::Mat& img) {
    grpc::ClientContext ctx;
    SetDeadline(&ctx, 60);
    v1::FrameAnalysis out;
    grpc::Status s = perception_->AnalyzeFrame(&ctx, MakeFrame(Raw(img), classroom), &out);
    EXPECT_TRUE(s.ok()) << s.error_message();
    if (!s.ok() || out.faces().empty()) return std::nullopt;
    return out.faces(0);
  }

  void Count(Tally& t, const std::optional<v1::FaceAnalysis>& face, const std::string* expected) {
    if (!face) {
      ++(expected ? t.genuine_no_face : t.strangers_no_face);
      return;
    }
    ++t.faces;
    if (face->has_age_gender()) {
      ++t.with_age;
      t.adults += face->age_gender().age_years() >= 18.0f;
    }
    if (expected) {
      ++t.genuine;
      if (!face->identity().known()) {
        ++t.falsely_rejected;
      } else if (face->identity().person_id() != *expected) {
        ++t.misnamed;
      }
    } else {
      ++t.strangers;
      t.strangers_rejected += !face->identity().known();
    }
  }

  void ExpectGoal(const std::string& dataset, const Tally& t) {
    std::printf(
        "[ open set ] %s: strangers rejected %d of %d (%d without a face), enrolled falsely "
        "rejected %d of %d, misnamed %d (%d without a face); age on %d of %d faces, %d >= 18\n",
        dataset.c_str(), t.strangers_rejected, t.strangers, t.strangers_no_face, t.falsely_rejected,
        t.genuine, t.misnamed, t.genuine_no_face, t.with_age, t.faces, t.adults);
    ASSERT_GT(t.genuine, 0);
    ASSERT_GT(t.strangers, 0);
    EXPECT_GE(t.strangers_rejected, 0.90 * t.strangers) << dataset;
    EXPECT_LE(t.falsely_rejected, 0.05 * t.genuine) << dataset;
    // Most faces are found (a detector regression would hollow out the counts above; the tiny
    // detector at 320 misses 19 of 125 ORL canvases, docs/faces-results.md).
    const int no_face = t.genuine_no_face + t.strangers_no_face;
    EXPECT_LE(5 * no_face, t.genuine + t.strangers + no_face) << dataset;
    // Every face carries an age estimate, and these adults are mostly estimated as adults.
    EXPECT_EQ(t.with_age, t.faces) << dataset;
    EXPECT_GE(t.adults, 0.8 * t.faces) << dataset;
  }

  std::unique_ptr<v1::People::Stub> people_;
  std::unique_ptr<v1::Perception::Stub> perception_;
};

TEST_F(OpenSetApiTest, OrlStrangersRejectedAndEnrolledAcceptedWithTheDefaultIdentity) {
  if (!Ready()) return;
  const std::string room = "orl-open-set";
  std::map<int, std::string> ids;
  for (int p = 21; p <= 35; ++p) {
    std::vector<cv::Mat> imgs;
    for (int i = 1; i <= 5; ++i) imgs.push_back(OrlImage(p, i));
    ids[p] = Enrol(room, "orl-s" + std::to_string(p), imgs, true);
    ASSERT_FALSE(ids[p].empty()) << "s" << p;
  }
  Tally t;
  for (int p = 21; p <= 35; ++p) {
    for (int i = 6; i <= 10; ++i) Count(t, Largest(room, InCanvas(OrlImage(p, i))), &ids[p]);
  }
  for (int p = 36; p <= 40; ++p) {
    for (int i = 1; i <= 10; ++i) Count(t, Largest(room, InCanvas(OrlImage(p, i))), nullptr);
  }
  ExpectGoal("ORL", t);
}

TEST_F(OpenSetApiTest, YaleStrangersRejectedAndEnrolledAcceptedWithTheDefaultIdentity) {
  if (!Ready()) return;
  const std::string room = "yale-open-set";
  std::map<int, std::string> ids;
  for (int s = 8; s <= 13; ++s) {
    std::vector<cv::Mat> imgs;
    for (const std::string& c : kYaleEnrol) imgs.push_back(YaleImage(s, c));
    ids[s] = Enrol(room, "yale-" + std::to_string(s), imgs, false);
    ASSERT_FALSE(ids[s].empty()) << "subject " << s;
  }
  Tally t;
  for (int s = 8; s <= 15; ++s) {
    const bool enrolled = s <= 13;
    for (const std::string& c : enrolled ? kYaleTest : std::vector<std::string>{}) {
      const cv::Mat img = YaleImage(s, c);
      if (!img.empty()) Count(t, Largest(room, img), &ids[s]);
    }
    if (enrolled) continue;
    for (const auto& cs : {kYaleEnrol, kYaleTest}) {
      for (const std::string& c : cs) {
        const cv::Mat img = YaleImage(s, c);
        if (!img.empty()) Count(t, Largest(room, img), nullptr);
      }
    }
  }
  ExpectGoal("Yale", t);
}

}  // namespace
}  // namespace rubi::testing
