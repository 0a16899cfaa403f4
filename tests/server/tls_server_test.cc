// TLS end to end: an in-process rubid on 127.0.0.1:0 serving a certificate
// for 127.0.0.1 and rubi.test signed by a CA made in the test, called through
// RubiClient (client/rubi_client.h TlsOptions, as every client tool uses it)
// over real gRPC: trusted and untrusted CAs, a plaintext client, the server
// name override, mutual TLS, and bearer tokens on top of TLS.
#include <fstream>

#include "client/rubi_client.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "server/credential.h"
#include "server/model_registry.h"
#include "server/rubid_server.h"
#include "tests/server/inprocess_rubid.h"
#include "tests/server/rubid_test_util.h"
#include "tests/server/tls_test_util.h"

namespace rubi::testing {
namespace {

using ::testing::HasSubstr;

class TlsServerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = MakeTempDir("rubi_tls_server_");
    ca_ = TestCa("test classroom CA");
    other_ca_ = TestCa("someone else's CA");
    server_ = WritePair(
        dir_, "server",
        TestLeaf(server::LeafKind::kServer, "rubi.test", {"127.0.0.1", "rubi.test"}, ca_));
    client_ = TestLeaf(server::LeafKind::kClient, "robot-1", {}, ca_);
    stranger_ = TestLeaf(server::LeafKind::kClient, "robot-x", {}, other_ca_);
    ca_file_ = (dir_ / "ca.crt").string();
    std::ofstream(ca_file_) << ca_.cert_pem;
    credentials_file_ = (dir_ / "credentials.yaml").string();
    std::ofstream(credentials_file_)
        << server::CredentialEntryYaml("robot-1", server::Role::kRobot,
                                       server::HashToken("robot-token"))
        << server::CredentialEntryYaml("teacher-1", server::Role::kTeacher,
                                       server::HashToken("teacher-token"));
  }
  void TearDown() override {
    rubid_.reset();
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }

  void StartRubid(bool mutual) {
    server::Config c = InProcessConfig();
    c.credentials_file = credentials_file_;
    c.tls_cert_file = server_.cert;
    c.tls_key_file = server_.key;
    if (mutual) c.tls_client_ca_file = ca_file_;
    auto s = StartInProcess(c);
    ASSERT_TRUE(s.ok()) << s.status();
    rubid_ = *std::move(s);
  }

  // TLS options trusting `ca` and, unless empty, presenting `client`.
  static client::TlsOptions Tls(const server::PemPair& ca, const server::PemPair& client = {}) {
    client::TlsOptions tls;
    tls.enabled = true;
    tls.root_certs_pem = ca.cert_pem;
    tls.cert_chain_pem = client.cert_pem;
    tls.private_key_pem = client.key_pem;
    return tls;
  }

  absl::StatusOr<v1::GetModelInfoResponse> ModelInfo(const client::TlsOptions& tls,
                                                     const std::string& token = "robot-token",
                                                     const std::string& host = "127.0.0.1") {
    client::ClientOptions o;
    o.target = host + ":" + std::to_string(rubid_->port());
    o.timeout = std::chrono::seconds(5);
    o.token = token;
    o.tls = tls;
    client::RubiClient client(o);
    return client.GetModelInfo();
  }

  fs::path dir_;
  server::PemPair ca_, other_ca_, client_, stranger_;
  TlsPaths server_;
  std::string ca_file_, credentials_file_;
  std::unique_ptr<server::RubidServer> rubid_;
};

TEST_F(TlsServerTest, ClientTrustingTheCaMakesRealCalls) {
  StartRubid(/*mutual=*/false);
  auto info = ModelInfo(Tls(ca_));
  ASSERT_TRUE(info.ok()) << info.status();
  ASSERT_EQ(info->models_size(), 1);
  EXPECT_EQ(info->models(0).name(), "test");
  EXPECT_EQ(info->models(0).num_labels(), 3u);
}

TEST_F(TlsServerTest, PlaintextClientIsUnavailable) {
  StartRubid(/*mutual=*/false);
  auto info = ModelInfo(client::TlsOptions());
  ASSERT_FALSE(info.ok());
  EXPECT_EQ(info.status().code(), absl::StatusCode::kUnavailable) << info.status();
}

TEST_F(TlsServerTest, ClientTrustingAnotherCaIsUnavailable) {
  StartRubid(/*mutual=*/false);
  auto info = ModelInfo(Tls(other_ca_));
  ASSERT_FALSE(info.ok());
  EXPECT_EQ(info.status().code(), absl::StatusCode::kUnavailable) << info.status();
}

TEST_F(TlsServerTest, ServerNameIsCheckedAndCanBeOverridden) {
  StartRubid(/*mutual=*/false);
  // "localhost" is not in the certificate (127.0.0.1 and rubi.test are).
  auto info = ModelInfo(Tls(ca_), "robot-token", "localhost");
  ASSERT_FALSE(info.ok());
  EXPECT_EQ(info.status().code(), absl::StatusCode::kUnavailable) << info.status();
  client::TlsOptions named = Tls(ca_);
  named.server_name = "rubi.test";
  info = ModelInfo(named, "robot-token", "localhost");
  EXPECT_TRUE(info.ok()) << info.status();
  named.server_name = "other.test";
  info = ModelInfo(named);
  ASSERT_FALSE(info.ok());
  EXPECT_EQ(info.status().code(), absl::StatusCode::kUnavailable) << info.status();
}

TEST_F(TlsServerTest, MutualTlsNeedsACertificateFromTheClientCa) {
  StartRubid(/*mutual=*/true);
  auto info = ModelInfo(Tls(ca_));
  ASSERT_FALSE(info.ok());
  EXPECT_EQ(info.status().code(), absl::StatusCode::kUnavailable) << info.status();
  info = ModelInfo(Tls(ca_, stranger_));
  ASSERT_FALSE(info.ok());
  EXPECT_EQ(info.status().code(), absl::StatusCode::kUnavailable) << info.status();
  info = ModelInfo(Tls(ca_, client_));
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_EQ(info->models(0).name(), "test");
}

TEST_F(TlsServerTest, BearerTokensAreStillCheckedOverTls) {
  StartRubid(/*mutual=*/true);
  auto info = ModelInfo(Tls(ca_, client_), /*token=*/"");
  ASSERT_FALSE(info.ok());
  EXPECT_EQ(info.status().code(), absl::StatusCode::kUnauthenticated);
  EXPECT_THAT(info.status().message(),
              HasSubstr("missing 'authorization: Bearer <token>' metadata"));
  info = ModelInfo(Tls(ca_, client_), "not-a-token");
  EXPECT_EQ(info.status().code(), absl::StatusCode::kUnauthenticated);

  client::ClientOptions o;
  o.target = "127.0.0.1:" + std::to_string(rubid_->port());
  o.token = "teacher-token";
  o.tls = Tls(ca_, client_);
  client::RubiClient teacher(o);
  v1::StartEpisodeRequest start;
  start.set_model("test");
  start.set_arm(v1::ARM_LEFT);
  auto started = teacher.StartEpisode(start);
  ASSERT_FALSE(started.ok());
  EXPECT_EQ(started.status().code(), absl::StatusCode::kPermissionDenied);
  EXPECT_EQ(started.status().message(),
            "credential 'teacher-1' has role teacher; rubi.v1.ActiveRecognition needs robot or "
            "admin");
}

}  // namespace
}  // namespace rubi::testing
