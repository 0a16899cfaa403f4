// `rubictl tls new-ca / new-server / new-client` (client/rubictl_tls.h) run as
// a process: the certificates verify against the CA with OpenSSL's own
// X509_verify_cert for the right purpose, carry the requested names, keys
// are mode 0600 and match, and existing files are never overwritten.
#include <openssl/x509.h>
#include <openssl/x509v3.h>
#include <sys/stat.h>
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <fstream>
#include <sstream>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "server/tls_certs.h"
#include "tests/server/rubid_test_util.h"

namespace rubi::testing {
namespace {

using ::testing::HasSubstr;
using ::testing::UnorderedElementsAre;

using Result = CommandResult;

Result Rubictl(const std::string& args) {
  return RunCommand(std::string(RUBICTL_PATH) + " " + args);
}

std::string ReadAll(const fs::path& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

server::X509Ptr LoadCert(const fs::path& path) {
  auto certs = server::ParseCertificates(ReadAll(path), path.string());
  EXPECT_TRUE(certs.ok()) << certs.status();
  if (!certs.ok()) return nullptr;
  return std::move((*certs)[0]);
}

// X509_verify_cert of `leaf` against `ca` alone, for `purpose`; the OpenSSL
// verify error code (X509_V_OK on success).
int Verify(X509* ca, X509* leaf, int purpose) {
  X509_STORE* store = X509_STORE_new();
  X509_STORE_add_cert(store, ca);
  X509_STORE_CTX* ctx = X509_STORE_CTX_new();
  X509_STORE_CTX_init(ctx, store, leaf, nullptr);
  X509_STORE_CTX_set_purpose(ctx, purpose);
  const int ok = X509_verify_cert(ctx);
  const int err = ok == 1 ? X509_V_OK : X509_STORE_CTX_get_error(ctx);
  X509_STORE_CTX_free(ctx);
  X509_STORE_free(store);
  return err;
}

mode_t Mode(const fs::path& path) {
  struct stat st {};
  EXPECT_EQ(stat(path.c_str(), &st), 0) << path;
  return st.st_mode & 0777;
}

class TlsRubictlTest : public ::testing::Test {
 protected:
  void SetUp() override { dir_ = MakeTempDir("rubi_tls_rubictl_"); }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  std::string P(const std::string& name) const { return (dir_ / name).string(); }
  void NewCa(const std::string& stem) {
    Result r =
        Rubictl("tls new-ca --out-cert " + P(stem + ".crt") + " --out-key " + P(stem + ".key"));
    ASSERT_EQ(r.exit_code, 0) << r.output;
  }

  fs::path dir_;
};

TEST_F(TlsRubictlTest, ServerCertificateVerifiesAgainstTheCaWithItsNames) {
  NewCa("ca");
  Result r = Rubictl("tls new-server --ca-cert " + P("ca.crt") + " --ca-key " + P("ca.key") +
                     " --host rubi.school.lan --host 10.1.2.3 --host ::1 --out-cert " +
                     P("server.crt") + " --out-key " + P("server.key"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("names DNS:rubi.school.lan IP:10.1.2.3 IP:::1"));
  EXPECT_THAT(r.output, HasSubstr("tls.cert_file: " + P("server.crt")));
  EXPECT_EQ(Mode(P("ca.key")), 0600u);
  EXPECT_EQ(Mode(P("server.key")), 0600u);

  server::X509Ptr ca = LoadCert(P("ca.crt"));
  server::X509Ptr leaf = LoadCert(P("server.crt"));
  ASSERT_TRUE(ca && leaf);
  EXPECT_EQ(X509_check_ca(ca.get()), 1);
  EXPECT_EQ(X509_check_ca(leaf.get()), 0);
  EXPECT_EQ(Verify(ca.get(), leaf.get(), X509_PURPOSE_SSL_SERVER), X509_V_OK);
  // Extended key usage serverAuth only: not usable as a client certificate.
  EXPECT_EQ(Verify(ca.get(), leaf.get(), X509_PURPOSE_SSL_CLIENT), X509_V_ERR_INVALID_PURPOSE);
  EXPECT_THAT(server::SubjectAltNames(leaf.get()),
              UnorderedElementsAre("DNS:rubi.school.lan", "IP:10.1.2.3", "IP:::1"));
  EXPECT_EQ(X509_check_host(leaf.get(), "rubi.school.lan", 0, 0, nullptr), 1);
  EXPECT_EQ(X509_check_host(leaf.get(), "other.school.lan", 0, 0, nullptr), 0);
  EXPECT_EQ(X509_check_ip_asc(leaf.get(), "10.1.2.3", 0), 1);
  EXPECT_EQ(X509_check_ip_asc(leaf.get(), "10.1.2.4", 0), 0);
  EXPECT_EQ(X509_cmp_time(X509_get0_notAfter(leaf.get()), nullptr), 1);  // in the future

  auto key = server::ParsePrivateKey(ReadAll(P("server.key")), "server.key");
  ASSERT_TRUE(key.ok()) << key.status();
  EXPECT_EQ(X509_check_private_key(leaf.get(), key->get()), 1);
  EXPECT_EQ(EVP_PKEY_get_bits(key->get()), 256);
  EXPECT_TRUE(EVP_PKEY_is_a(key->get(), "EC"));

  // Another CA does not vouch for it.
  NewCa("other");
  server::X509Ptr other = LoadCert(P("other.crt"));
  EXPECT_EQ(Verify(other.get(), leaf.get(), X509_PURPOSE_SSL_SERVER),
            X509_V_ERR_UNABLE_TO_GET_ISSUER_CERT_LOCALLY);
}

TEST_F(TlsRubictlTest, ClientCertificateIsForClients) {
  NewCa("ca");
  Result r = Rubictl("tls new-client --ca-cert " + P("ca.crt") + " --ca-key " + P("ca.key") +
                     " --name robot-1 --days 30 --out-cert " + P("robot-1.crt") + " --out-key " +
                     P("robot-1.key"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  server::X509Ptr ca = LoadCert(P("ca.crt"));
  server::X509Ptr leaf = LoadCert(P("robot-1.crt"));
  ASSERT_TRUE(ca && leaf);
  EXPECT_EQ(Verify(ca.get(), leaf.get(), X509_PURPOSE_SSL_CLIENT), X509_V_OK);
  EXPECT_EQ(Verify(ca.get(), leaf.get(), X509_PURPOSE_SSL_SERVER), X509_V_ERR_INVALID_PURPOSE);
  // --days 30: expired 31 days from now, not 29.
  time_t t29 = time(nullptr) + 29 * 86400, t31 = time(nullptr) + 31 * 86400;
  EXPECT_EQ(X509_cmp_time(X509_get0_notAfter(leaf.get()), &t29), 1);
  EXPECT_EQ(X509_cmp_time(X509_get0_notAfter(leaf.get()), &t31), -1);
  EXPECT_EQ(Mode(P("robot-1.key")), 0600u);
}

TEST_F(TlsRubictlTest, ExistingFilesAreNeverOverwritten) {
  NewCa("ca");
  const std::string before = ReadAll(P("ca.crt"));
  const std::string key_before = ReadAll(P("ca.key"));
  Result r = Rubictl("tls new-ca --out-cert " + P("ca.crt") + " --out-key " + P("ca.key"));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_THAT(r.output, HasSubstr(P("ca.crt") + " already exists; refusing to overwrite it"));
  EXPECT_EQ(ReadAll(P("ca.crt")), before);
  EXPECT_EQ(ReadAll(P("ca.key")), key_before);
  // Only the key exists: still refused, and no certificate is left behind.
  std::ofstream(P("lonely.key")) << "x";
  r = Rubictl("tls new-server --ca-cert " + P("ca.crt") + " --ca-key " + P("ca.key") +
              " --host rubi.lan --out-cert " + P("lonely.crt") + " --out-key " + P("lonely.key"));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_THAT(r.output, HasSubstr(P("lonely.key") + " already exists"));
  EXPECT_FALSE(fs::exists(P("lonely.crt")));
  EXPECT_EQ(ReadAll(P("lonely.key")), "x");
}

TEST_F(TlsRubictlTest, BadInputIsRefused) {
  NewCa("ca");
  Result r = Rubictl("tls new-server --ca-cert " + P("ca.crt") + " --ca-key " + P("ca.key") +
                     " --host 'rubi.lan,DNS:evil.com' --out-cert " + P("s.crt") + " --out-key " +
                     P("s.key"));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_THAT(r.output, HasSubstr("host 'rubi.lan,DNS:evil.com' is neither an IP address nor a "
                                  "DNS name"));
  EXPECT_FALSE(fs::exists(P("s.crt")));
  NewCa("other");
  // A CA certificate with someone else's key.
  r = Rubictl("tls new-server --ca-cert " + P("ca.crt") + " --ca-key " + P("other.key") +
              " --host rubi.lan --out-cert " + P("s.crt") + " --out-key " + P("s.key"));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_THAT(r.output, HasSubstr("the CA key does not belong to the CA certificate"));
  r = Rubictl("tls new-server --ca-cert " + P("missing.crt") + " --ca-key " + P("ca.key") +
              " --host rubi.lan --out-cert " + P("s.crt") + " --out-key " + P("s.key"));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_THAT(r.output, HasSubstr("cannot read --ca-cert " + P("missing.crt")));
}

}  // namespace
}  // namespace rubi::testing
