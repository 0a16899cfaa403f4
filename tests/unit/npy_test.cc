#include "models/common/npy.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <fstream>

namespace rubi {
namespace {

namespace fs = std::filesystem;
using ::testing::ElementsAre;
using ::testing::HasSubstr;

class NpyTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("rubi_npy_test_" + std::to_string(getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  // Writes a hand-made .npy file: preamble, `dict` padded to 64 bytes, data.
  fs::path WriteRaw(const std::string& name, int major, std::string dict, const std::string& data) {
    const size_t preamble = major == 1 ? 10 : 12;
    while ((preamble + dict.size() + 1) % 64 != 0) dict += ' ';
    dict += '\n';
    std::string bytes = "\x93NUMPY";
    bytes += static_cast<char>(major);
    bytes += '\0';
    const uint32_t n = static_cast<uint32_t>(dict.size());
    bytes += static_cast<char>(n & 0xff);
    bytes += static_cast<char>(n >> 8);
    if (major != 1) {
      bytes += static_cast<char>(n >> 16);
      bytes += static_cast<char>(n >> 24);
    }
    bytes += dict + data;
    const fs::path p = dir_ / name;
    std::ofstream(p, std::ios::binary) << bytes;
    return p;
  }

  fs::path dir_;
};

TEST_F(NpyTest, RoundTripFloat32And64) {
  NpyArray a{{2, 3}, {0.5, -1.25, 3.0, 4.0, 1e-3, -7.5}};
  for (NpyDtype dtype : {NpyDtype::kFloat32, NpyDtype::kFloat64}) {
    const fs::path p = dir_ / "a.npy";
    ASSERT_TRUE(WriteNpy(p, a, dtype).ok());
    auto back = ReadNpy(p);
    ASSERT_TRUE(back.ok()) << back.status();
    EXPECT_THAT(back->shape, ElementsAre(2, 3));
    ASSERT_EQ(back->data.size(), 6u);
    for (size_t i = 0; i < 6; ++i) {
      if (dtype == NpyDtype::kFloat64) {
        EXPECT_EQ(back->data[i], a.data[i]);
      } else {
        EXPECT_EQ(back->data[i], static_cast<double>(static_cast<float>(a.data[i])));
      }
    }
    // Header padded so that the data starts on a 64-byte boundary.
    const size_t item = dtype == NpyDtype::kFloat32 ? 4 : 8;
    EXPECT_EQ((fs::file_size(p) - 6 * item) % 64, 0u);
  }
}

TEST_F(NpyTest, OneDimensionalAndScalarShapes) {
  ASSERT_TRUE(WriteNpy(dir_ / "v.npy", NpyArray{{4}, {1, 2, 3, 4}}).ok());
  auto v = ReadNpy(dir_ / "v.npy");
  ASSERT_TRUE(v.ok());
  EXPECT_THAT(v->shape, ElementsAre(4));
  EXPECT_THAT(v->data, ElementsAre(1, 2, 3, 4));
  ASSERT_TRUE(WriteNpy(dir_ / "s.npy", NpyArray{{}, {2.5}}, NpyDtype::kFloat64).ok());
  auto s = ReadNpy(dir_ / "s.npy");
  ASSERT_TRUE(s.ok());
  EXPECT_TRUE(s->shape.empty());
  EXPECT_EQ(s->size(), 1);
  EXPECT_THAT(s->data, ElementsAre(2.5));
}

TEST_F(NpyTest, ReadsHandWrittenVersion1And2) {
  float vals[2] = {1.5f, -2.0f};
  std::string data(reinterpret_cast<const char*>(vals), sizeof(vals));
  auto v1 = ReadNpy(
      WriteRaw("v1.npy", 1, "{'descr': '<f4', 'fortran_order': False, 'shape': (2,), }", data));
  ASSERT_TRUE(v1.ok()) << v1.status();
  EXPECT_THAT(v1->data, ElementsAre(1.5, -2.0));
  auto v2 = ReadNpy(
      WriteRaw("v2.npy", 2, "{'descr': '<f4', 'fortran_order': False, 'shape': (1, 2), }", data));
  ASSERT_TRUE(v2.ok()) << v2.status();
  EXPECT_THAT(v2->shape, ElementsAre(1, 2));
  EXPECT_THAT(v2->data, ElementsAre(1.5, -2.0));
}

TEST_F(NpyTest, TruncatedFileIsDataLossWithSizes) {
  const fs::path p = dir_ / "obs.npy";
  NpyArray a{{136, 136}, std::vector<double>(136 * 136, 0.25)};
  ASSERT_TRUE(WriteNpy(p, a).ok());
  fs::resize_file(p, fs::file_size(p) - 100);
  auto r = ReadNpy(p);
  EXPECT_EQ(r.status().code(), absl::StatusCode::kDataLoss);
  EXPECT_THAT(std::string(r.status().message()),
              HasSubstr("file " + p.string() +
                        ": header says 136x136 float32 = 73984 bytes, file has 73884"));
}

TEST_F(NpyTest, Errors) {
  auto missing = ReadNpy(dir_ / "nope.npy");
  EXPECT_EQ(missing.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(std::string(missing.status().message()), HasSubstr("nope.npy"));

  std::ofstream(dir_ / "junk.npy") << "definitely not numpy";
  EXPECT_EQ(ReadNpy(dir_ / "junk.npy").status().code(), absl::StatusCode::kDataLoss);

  auto i4 =
      ReadNpy(WriteRaw("i4.npy", 1, "{'descr': '<i4', 'fortran_order': False, 'shape': (1,), }",
                       std::string(4, '\0')));
  EXPECT_EQ(i4.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(i4.status().message()), HasSubstr("'<i4'"));

  auto fortran =
      ReadNpy(WriteRaw("f.npy", 1, "{'descr': '<f4', 'fortran_order': True, 'shape': (1, 1), }",
                       std::string(4, '\0')));
  EXPECT_EQ(fortran.status().code(), absl::StatusCode::kInvalidArgument);

  EXPECT_EQ(WriteNpy(dir_ / "bad.npy", NpyArray{{2, 2}, {1, 2, 3}}).code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace rubi
