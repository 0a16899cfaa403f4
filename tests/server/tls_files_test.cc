// rubid's TLS startup checks (server/tls_files.h): missing and non-PEM files,
// a key that belongs to another certificate, expired and not-yet-valid
// certificates, key file permissions; the same errors through
// RubidServer::Start, and rubid exiting 1 on one.
#include "server/tls_files.h"

#include <sys/stat.h>
#include <sys/wait.h>

#include <fstream>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "server/model_registry.h"
#include "server/rubid_server.h"
#include "tests/server/inprocess_rubid.h"
#include "tests/server/rubid_test_util.h"
#include "tests/server/tls_test_util.h"

namespace rubi::testing {
namespace {

using ::testing::HasSubstr;
using ::testing::IsEmpty;

class TlsFilesTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = MakeTempDir("rubi_tls_files_");
    ca_ = TestCa("files CA");
    server_ = WritePair(dir_, "server",
                        TestLeaf(server::LeafKind::kServer, "rubi.test", {"rubi.test"}, ca_));
    other_ = WritePair(dir_, "other",
                       TestLeaf(server::LeafKind::kServer, "other.test", {"other.test"}, ca_));
    ca_file_ = Write("ca.crt", ca_.cert_pem);
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  std::string Write(const std::string& name, const std::string& text) {
    const std::string path = (dir_ / name).string();
    std::ofstream(path) << text;
    return path;
  }

  fs::path dir_;
  server::PemPair ca_;
  TlsPaths server_, other_;
  std::string ca_file_;
};

TEST_F(TlsFilesTest, GoodFilesLoadWithoutWarnings) {
  auto files = server::LoadServerTls(server_.cert, server_.key, ca_file_);
  ASSERT_TRUE(files.ok()) << files.status();
  EXPECT_THAT(files->warnings, IsEmpty());
  EXPECT_THAT(files->cert_chain_pem, HasSubstr("-----BEGIN CERTIFICATE-----"));
  EXPECT_THAT(files->private_key_pem, HasSubstr("-----BEGIN PRIVATE KEY-----"));
  EXPECT_EQ(files->client_ca_pem, ca_.cert_pem);
  EXPECT_THAT(files->summary, HasSubstr("/O=rubi/CN=rubi.test, names [DNS:rubi.test]"));
  EXPECT_THAT(files->summary, HasSubstr("client certificates required"));
}

TEST_F(TlsFilesTest, MissingFilesAreNotFound) {
  const std::string missing = (dir_ / "nope.crt").string();
  auto files = server::LoadServerTls(missing, server_.key, "");
  EXPECT_EQ(files.status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(files.status().message(), "cannot read tls.cert_file (--tls-cert-file) " + missing);
  files = server::LoadServerTls(server_.cert, missing, "");
  EXPECT_EQ(files.status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(files.status().message(), "cannot read tls.key_file (--tls-key-file) " + missing);
  files = server::LoadServerTls(server_.cert, server_.key, missing);
  EXPECT_EQ(files.status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(files.status().message(),
            "cannot read tls.client_ca_file (--tls-client-ca-file) " + missing);
}

TEST_F(TlsFilesTest, NonPemFilesAreInvalid) {
  const std::string junk = Write("junk.txt", "this is not a certificate\n");
  auto files = server::LoadServerTls(junk, server_.key, "");
  EXPECT_EQ(files.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(files.status().message(),
              HasSubstr("tls.cert_file (--tls-cert-file) " + junk +
                        " is not a PEM certificate file: it has no '-----BEGIN CERTIFICATE-----' "
                        "block"));
  files = server::LoadServerTls(server_.cert, junk, "");
  EXPECT_EQ(files.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(files.status().message(),
              HasSubstr("tls.key_file (--tls-key-file) " + junk + " is not a PEM private key"));
  // A certificate given as the key is not a key either.
  files = server::LoadServerTls(server_.cert, server_.cert, "");
  EXPECT_EQ(files.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(files.status().message(), HasSubstr("is not a PEM private key"));
  files = server::LoadServerTls(server_.cert, server_.key, junk);
  EXPECT_EQ(files.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(files.status().message(), HasSubstr("tls.client_ca_file (--tls-client-ca-file) " +
                                                  junk + " is not a PEM certificate file"));
  // A damaged block (base64 cut short) is named as such.
  std::string cut = ca_.cert_pem;
  cut.erase(40, 30);
  const std::string damaged = Write("damaged.crt", cut);
  files = server::LoadServerTls(damaged, server_.key, "");
  EXPECT_EQ(files.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(files.status().message(), HasSubstr("holds a PEM certificate block that does not "
                                                  "parse"));
}

TEST_F(TlsFilesTest, KeyOfAnotherCertificateIsRefused) {
  auto files = server::LoadServerTls(server_.cert, other_.key, "");
  EXPECT_EQ(files.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(files.status().message(),
              HasSubstr("tls.key_file (--tls-key-file) " + other_.key +
                        " does not belong to the certificate in tls.cert_file (--tls-cert-file) " +
                        server_.cert + " (/O=rubi/CN=rubi.test)"));
}

TEST_F(TlsFilesTest, ExpiredAndNotYetValidCertificatesSayWhen) {
  server::CertSpec spec;
  spec.common_name = "old.test";
  spec.hosts = {"old.test"};
  spec.valid_days = 10;
  // 2020-01-01 00:00:00 UTC + 10 days.
  spec.now = absl::FromUnixSeconds(1577836800);
  auto old = server::MakeLeaf(server::LeafKind::kServer, spec, ca_);
  ASSERT_TRUE(old.ok()) << old.status();
  TlsPaths old_files = WritePair(dir_, "old", *old);
  auto files = server::LoadServerTls(old_files.cert, old_files.key, "");
  EXPECT_EQ(files.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(files.status().message(),
              HasSubstr("the certificate in tls.cert_file (--tls-cert-file) " + old_files.cert +
                        " (/O=rubi/CN=old.test) expired on 2020-01-11 00:00:00 UTC"));
  // The same files were fine on 2020-01-05; within 30 days of expiry they warn.
  files = server::LoadServerTls(old_files.cert, old_files.key, "",
                                absl::FromUnixSeconds(1577836800 + 4 * 86400));
  ASSERT_TRUE(files.ok()) << files.status();
  ASSERT_EQ(files->warnings.size(), 1u);
  EXPECT_THAT(files->warnings[0], HasSubstr("expires on 2020-01-11 00:00:00 UTC (within 30 days)"));
  // ...and not valid yet on 2019-12-31 (valid from 5 minutes before `now`).
  files = server::LoadServerTls(old_files.cert, old_files.key, "",
                                absl::FromUnixSeconds(1577836800 - 86400));
  EXPECT_EQ(files.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(files.status().message(), HasSubstr("is not valid before 2019-12-31 23:55:00 UTC"));
}

TEST_F(TlsFilesTest, GroupReadableKeyWarns) {
  ASSERT_EQ(chmod(server_.key.c_str(), 0640), 0);
  auto files = server::LoadServerTls(server_.cert, server_.key, "");
  ASSERT_TRUE(files.ok()) << files.status();
  ASSERT_EQ(files->warnings.size(), 1u);
  EXPECT_EQ(files->warnings[0], "tls.key_file (--tls-key-file) " + server_.key +
                                    " is readable by group or others (mode 0640): anyone who "
                                    "reads it can impersonate rubid; run chmod 600 " +
                                    server_.key);
}

TEST_F(TlsFilesTest, RubidServerStartRefusesAMismatchedKey) {
  server::Config c = InProcessConfig();
  c.tls_cert_file = server_.cert;
  c.tls_key_file = other_.key;
  auto s = StartInProcess(c);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.status().message(), HasSubstr("does not belong to the certificate"));
}

TEST_F(TlsFilesTest, RubidExitsOneOnAMissingKeyFile) {
  const fs::path models = MakeTempDir("rubi_tls_models_");
  WriteTestModel(models);
  const std::string missing = (dir_ / "missing.key").string();
  RubidProcess rubid;
  rubid.Spawn({"--listen", "127.0.0.1:0", "--metrics-listen", "", "--store",
               ":memory:", "--model-dir", (models / "test").string(), "--tls-cert-file",
               server_.cert, "--tls-key-file", missing});
  auto status = rubid.WaitExit(std::chrono::seconds(20));
  ASSERT_TRUE(status.has_value()) << rubid.Stderr();
  EXPECT_TRUE(WIFEXITED(*status));
  EXPECT_EQ(WEXITSTATUS(*status), 1) << rubid.Stderr();
  EXPECT_THAT(rubid.Stderr(), HasSubstr("rubid failed to start: cannot read tls.key_file "
                                        "(--tls-key-file) " +
                                        missing));
  std::error_code ec;
  fs::remove_all(models, ec);
}

}  // namespace
}  // namespace rubi::testing
