// rubid started on broken files: a store that is not SQLite, a truncated or
// header-damaged SQLite store, a store path that is a directory, and object
// model directories with a garbled or truncated manifest.json or .npy file.
// Each time the process must exit with status 1 (a startup error, not a
// signal) within a few seconds, and its log must name the file at fault.
#include <sqlite3.h>

#include <fstream>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "models/aor/object_model.h"
#include "server/store/sqlite_store.h"
#include "tests/server/rubid_test_util.h"

namespace rubi::testing {
namespace {

using ::testing::HasSubstr;

std::string Slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}
void Put(const fs::path& p, const std::string& bytes) {
  std::ofstream(p, std::ios::binary | std::ios::trunc) << bytes;
}

class StartupCorruptTest : public ::testing::Test {
 protected:
  void SetUp() override { tmp_ = MakeTempDir("rubi_fault_startup_"); }
  void TearDown() override { fs::remove_all(tmp_); }

  // A model with observation models and Dirichlet parameters, so the
  // directory holds several .npy files.
  fs::path WriteModel(const std::string& name) {
    aor::testing::TestModelSpec spec;
    spec.name = name;
    spec.obs_bins = 4;
    spec.dirichlet = true;
    fs::path dir = tmp_ / name;
    absl::Status s = aor::SaveObjectModel(aor::testing::MakeTestModel(spec), dir, "fault test\n");
    EXPECT_TRUE(s.ok()) << s;
    return dir;
  }

  // A valid store with two people and a few sightings, closed.
  fs::path WriteStore() {
    fs::path p = tmp_ / "rubi.db";
    auto store = server::SqliteStore::OpenFile(p.string());
    EXPECT_TRUE(store.ok()) << store.status();
    for (const char* name : {"Ann", "Bob"}) {
      EXPECT_TRUE(
          (*store)->AddPerson("room", name, "toddler", "deep", {{1, 2, 3}}, absl::Now()).ok());
    }
    std::vector<server::SightingRecord> rows(40);
    for (auto& r : rows) {
      r.classroom = "room";
      r.robot = "r";
      r.camera = "c";
      r.capture_time = absl::Now();
      r.pipeline = "deep";
      r.feature.assign(128, 0.5f);
    }
    EXPECT_TRUE((*store)->AddSightings(rows).ok());
    return p;
  }

  // Runs rubid to its exit; expects status 1 and `needle` in its log.
  void ExpectStartupFailure(const fs::path& model_dir, const fs::path& store,
                            const std::string& needle) {
    RubidProcess rubid;
    rubid.Spawn({"--listen", "127.0.0.1:0", "--metrics-listen", "", "--faces", "false",
                 "--model-dir", model_dir.string(), "--store", store.string(), "--log-level",
                 "warn"});
    std::optional<int> status = rubid.WaitExit(std::chrono::seconds(20));
    ASSERT_TRUE(status.has_value()) << "rubid kept running: " << rubid.Stderr();
    EXPECT_TRUE(WIFEXITED(*status))
        << "rubid died of signal " << (WIFSIGNALED(*status) ? WTERMSIG(*status) : 0) << ": "
        << rubid.Stderr();
    if (WIFEXITED(*status)) {
      EXPECT_EQ(WEXITSTATUS(*status), 1) << rubid.Stderr();
    }
    EXPECT_THAT(rubid.Stderr(), HasSubstr(needle));
    EXPECT_THAT(rubid.Stderr(), HasSubstr("rubid failed to start"));
  }

  fs::path tmp_;
};

TEST_F(StartupCorruptTest, StoreThatIsNotSqlite) {
  fs::path store = tmp_ / "rubi.db";
  std::string junk(8192, '\0');
  for (size_t i = 0; i < junk.size(); ++i) junk[i] = static_cast<char>(i * 131 + 7);
  Put(store, junk);
  ExpectStartupFailure(WriteModel("m"), store, store.string());
}

TEST_F(StartupCorruptTest, TruncatedSqliteStore) {
  fs::path store = WriteStore();
  const std::string full = Slurp(store);
  ASSERT_GT(full.size(), 8192u);
  fs::remove(tmp_ / "rubi.db-wal");
  fs::remove(tmp_ / "rubi.db-shm");
  Put(store, full.substr(0, 4096 + 100));  // page 1 and part of page 2
  ExpectStartupFailure(WriteModel("m"), store, store.string());
}

TEST_F(StartupCorruptTest, SqliteStoreWithDamagedHeader) {
  fs::path store = WriteStore();
  std::string bytes = Slurp(store);
  fs::remove(tmp_ / "rubi.db-wal");
  fs::remove(tmp_ / "rubi.db-shm");
  bytes[16] = 0x01;  // page size 0x01xx: not a power of two
  bytes[17] = 0x23;
  Put(store, bytes);
  ExpectStartupFailure(WriteModel("m"), store, store.string());
}

TEST_F(StartupCorruptTest, StorePathIsADirectory) {
  fs::path store = tmp_ / "a-directory.db";
  fs::create_directories(store);
  ExpectStartupFailure(WriteModel("m"), store, store.string());
}

TEST_F(StartupCorruptTest, GarbledManifest) {
  fs::path model = WriteModel("m");
  Put(model / "manifest.json", "{\"format\": \"rubi.object_model\", \"labels\": [1, ");
  ExpectStartupFailure(model, tmp_ / "rubi.db", (model / "manifest.json").string());
}

TEST_F(StartupCorruptTest, TruncatedNpy) {
  fs::path model = WriteModel("m");
  std::vector<fs::path> npys;
  for (const auto& e : fs::directory_iterator(model)) {
    if (e.path().extension() == ".npy") npys.push_back(e.path());
  }
  ASSERT_FALSE(npys.empty());
  std::sort(npys.begin(), npys.end());
  for (const fs::path& npy : npys) {
    SCOPED_TRACE(npy.string());
    const std::string full = Slurp(npy);
    Put(npy, full.substr(0, full.size() - 5));
    ExpectStartupFailure(model, tmp_ / "rubi.db", npy.filename().string());
    Put(npy, full.substr(0, 20));  // inside the header
    ExpectStartupFailure(model, tmp_ / "rubi.db", npy.filename().string());
    Put(npy, full);
  }
}

TEST_F(StartupCorruptTest, NpyWithGarbageHeader) {
  fs::path model = WriteModel("m");
  for (const auto& e : fs::directory_iterator(model)) {
    if (e.path().extension() != ".npy") continue;
    std::string bytes = Slurp(e.path());
    for (size_t i = 10; i < std::min<size_t>(bytes.size(), 60); ++i) bytes[i] = '\x7f';
    Put(e.path(), bytes);
    ExpectStartupFailure(model, tmp_ / "rubi.db", e.path().filename().string());
    return;
  }
  FAIL() << "the model has no .npy file";
}

}  // namespace
}  // namespace rubi::testing
