// Fuzzing the tracks.json reader of rubi-train (models/aor_learn/dataset.h
// ReadTrackDataset). The seed is a real procedural dataset written in the
// fixture (3 objects, 48x48 PNGs); each iteration writes a mutated tracks.json
// next to its images and reads it, with and without the image checks.
// Mutations are structure-aware (a random node of the parsed document is
// replaced by a boundary number, a wrong type, a hostile path, or removed;
// arrays are duplicated or emptied) or byte-level on the text, plus deeply
// nested documents. Property: OK (a dataset that satisfies the header's
// invariants) or INVALID_ARGUMENT / DATA_LOSS / NOT_FOUND naming the file.
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>

#include "gtest/gtest.h"
#include "models/aor_learn/dataset.h"
#include "models/aor_learn/procedural.h"
#include "nlohmann/json.hpp"
#include "tests/fuzz/fuzz_util.h"

namespace rubi::fuzz {
namespace {

namespace fs = std::filesystem;
using absl::StatusCode;
using nlohmann::json;

std::string ReadText(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

class TracksFuzz : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = new fs::path(fs::temp_directory_path() /
                         ("rubi_tracks_fuzz_" + std::to_string(::getpid())));
    fs::remove_all(*root_);
    aor::learn::ProceduralOptions o;
    o.out_dir = *root_ / "seed";
    o.num_objects = 3;
    o.train_grasps = 2;
    o.test_grasps = 1;
    o.frames = 4;
    o.image_size = 48;
    o.photo_dir = *root_ / "no-photos";
    auto ds = aor::learn::BuildProceduralDataset(o);
    ASSERT_TRUE(ds.ok()) << ds.status();
    seed_ = new std::string(ReadText(o.out_dir / "tracks.json"));
    fs::create_directories(*root_ / "fuzz");
    fs::create_directory_symlink(o.out_dir / "img", *root_ / "fuzz" / "img");
  }
  static void TearDownTestSuite() {
    if (root_ != nullptr) fs::remove_all(*root_);
    delete root_;
    delete seed_;
    root_ = nullptr;
    seed_ = nullptr;
  }

  static inline fs::path* root_ = nullptr;
  static inline std::string* seed_ = nullptr;
};

json InterestingJson(std::mt19937_64& rng) {
  switch (Below(rng, 16)) {
    case 0:
      return nullptr;
    case 1:
      return json::array();
    case 2:
      return json::object();
    case 3:
      return Coin(rng);
    case 4:
      return std::numeric_limits<int64_t>::max();
    case 5:
      return std::numeric_limits<int64_t>::min();
    case 6:
      return std::numeric_limits<uint64_t>::max();
    case 7:
      return 2147483647;
    case 8:
      return -2147483648LL;
    case 9:
      return 1e308;
    case 10:
      return -1e308;
    case 11:
      return 4.9e-324;
    case 12:
      return Pick(rng, std::vector<std::string>{"", "left", "right", "train", "test", "obj0",
                                                "../../etc/passwd", "/dev/zero", "img",
                                                "img/missing.png", "tracks.json"});
    case 13:
      return json::array({InterestingDouble(rng) * 1e6, -1, 0, 2147483647});
    default: {
      const double d = InterestingDouble(rng);
      return std::isfinite(d) ? json(d) : json(1e300);
    }
  }
}

// Every node of `j`, for picking one to mutate.
void Collect(json& j, std::vector<json*>* out) {
  out->push_back(&j);
  if (j.is_array() || j.is_object()) {
    for (auto& child : j) Collect(child, out);
  }
}

std::string MutateTracks(std::mt19937_64& rng, const std::string& text) {
  json j = json::parse(text);
  const int ops = 1 + static_cast<int>(Below(rng, 3));
  for (int op = 0; op < ops; ++op) {
    std::vector<json*> nodes;
    Collect(j, &nodes);
    json* n = nodes[Below(rng, nodes.size())];
    switch (Below(rng, 5)) {
      case 0:
      case 1:
        *n = InterestingJson(rng);
        break;
      case 2:  // remove a member or element
        if (n->is_object() && !n->empty()) {
          auto it = n->begin();
          std::advance(it, static_cast<long>(Below(rng, n->size())));
          n->erase(it.key());
        } else if (n->is_array() && !n->empty()) {
          n->erase(n->begin() + static_cast<long>(Below(rng, n->size())));
        }
        break;
      case 3:  // duplicate an element (repeated ids, labels, frames)
        if (n->is_array() && !n->empty()) n->push_back((*n)[Below(rng, n->size())]);
        break;
      default:  // a number nudged or scaled
        if (n->is_number()) *n = n->get<double>() * Pick(rng, std::vector<double>{-1, 1e9, 1e-9});
        break;
    }
  }
  return j.dump();
}

std::string Pathological(std::mt19937_64& rng) {
  const size_t depth = 1000 + Below(rng, 20000);
  if (Coin(rng)) return std::string(depth, '[') + std::string(depth, ']');
  std::string s;
  for (size_t d = 0; d < depth; ++d) s += "{\"labels\":";
  return s + "1" + std::string(depth, '}');
}

void CheckDataset(const aor::learn::TrackDataset& ds) {
  ASSERT_FALSE(ds.labels.empty());
  ASSERT_FALSE(ds.tracks.empty());
  for (const auto& t : ds.tracks) {
    ASSERT_GE(t.label, 0);
    ASSERT_LT(static_cast<size_t>(t.label), ds.labels.size());
    ASSERT_GE(t.frames.size(), 2u);
    for (size_t i = 0; i < t.frames.size(); ++i) {
      EXPECT_TRUE(std::isfinite(t.frames[i].angle));
      if (i > 0) {
        EXPECT_LE(t.frames[i - 1].angle, t.frames[i].angle);
      }
      if (t.frames[i].bbox) {
        EXPECT_GT(t.frames[i].bbox->area(), 0);
      }
    }
  }
}

TEST_F(TracksFuzz, SeedReads) {
  std::ofstream(*root_ / "fuzz" / "tracks.json") << *seed_;
  auto ds = aor::learn::ReadTrackDataset(*root_ / "fuzz");
  ASSERT_TRUE(ds.ok()) << ds.status();
  CheckDataset(*ds);
}

TEST_F(TracksFuzz, MutatedTracksJson) {
  const fs::path dir = *root_ / "fuzz";
  const std::vector<std::string> corpus = {*seed_};
  const std::vector<std::string> dict = {"\"bbox\":[",  "\"angle\":", "\"frames\":[]",
                                         "null",        "1e999",      "-0",
                                         "\"\\u0000\"", "\"\\ud800\""};
  ForEachIteration(Params(600), [&](int, std::mt19937_64& rng) {
    std::string text;
    switch (Below(rng, 8)) {
      case 0:
        text = Pathological(rng);
        break;
      case 1:
      case 2:
        text = MutateBytes(rng, *seed_, corpus, dict);
        break;
      default:
        text = MutateTracks(rng, *seed_);
    }
    {
      std::ofstream out(dir / "tracks.json", std::ios::binary | std::ios::trunc);
      out << text;
    }
    const bool check_images = Coin(rng, 0.3);
    absl::StatusOr<aor::learn::TrackDataset> ds = aor::learn::ReadTrackDataset(dir, check_images);
    ASSERT_TRUE(StatusAllowed(
        ds.status(), {StatusCode::kInvalidArgument, StatusCode::kDataLoss, StatusCode::kNotFound}))
        << text.substr(0, 2000);
    if (!ds.ok()) {
      EXPECT_NE(ds.status().message().find(dir.string()), std::string::npos)
          << "the message must name the file: " << ds.status();
      return;
    }
    CheckDataset(*ds);
  });
}

// Regression: bbox numbers were converted with get<int>() (undefined for a
// double beyond int's range) and x + width overflowed int in the image
// check; both are now refused as INVALID_ARGUMENT naming the frame.
TEST_F(TracksFuzz, BboxBeyondIntRangeIsRefused) {
  const fs::path dir = *root_ / "fuzz";
  for (const char* box : {"[2147483000, 0, 1000, 10]", "[0, 0, 1e300, 10]", "[-1e300, 0, 5, 5]",
                          "[0, 0, 18446744073709551615, 3]"}) {
    json j = json::parse(*seed_);
    j["tracks"][0]["frames"][0]["bbox"] = json::parse(box);
    std::ofstream(dir / "tracks.json", std::ios::trunc) << j.dump();
    for (bool check_images : {false, true}) {
      auto ds = aor::learn::ReadTrackDataset(dir, check_images);
      EXPECT_EQ(ds.status().code(), StatusCode::kInvalidArgument) << box << ds.status();
      EXPECT_NE(ds.status().message().find("bbox"), std::string::npos) << ds.status();
    }
  }
}

}  // namespace
}  // namespace rubi::fuzz
