// Config: YAML parsing, unknown keys, flag overrides, validation messages.
#include "server/config.h"

#include <filesystem>
#include <fstream>
#include <sstream>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace rubi::server {
namespace {

using ::testing::HasSubstr;

TEST(ConfigTest, ParsesEveryKey) {
  auto c = ParseConfigYaml(R"(
listen: 0.0.0.0:6000
metrics_listen: ""
port_file: /tmp/p
log_level: debug
models: [/a, /b]
episodes: {idle_timeout_seconds: 2.5, capacity: 7, default_max_steps: 9, tombstones: 3}
grpc: {max_message_bytes: 2048, shutdown_grace_seconds: 1}
)",
                           "test.yaml");
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_EQ(c->listen, "0.0.0.0:6000");
  EXPECT_EQ(c->metrics_listen, "");
  EXPECT_EQ(c->port_file, "/tmp/p");
  EXPECT_EQ(c->log_level, "debug");
  EXPECT_THAT(c->model_dirs, ::testing::ElementsAre("/a", "/b"));
  EXPECT_DOUBLE_EQ(c->idle_timeout_seconds, 2.5);
  EXPECT_EQ(c->max_episodes, 7);
  EXPECT_EQ(c->default_max_steps, 9);
  EXPECT_EQ(c->tombstones, 3);
  EXPECT_EQ(c->max_message_bytes, 2048);
  EXPECT_DOUBLE_EQ(c->shutdown_grace_seconds, 1.0);
  EXPECT_TRUE(ValidateConfig(*c).ok());
}

TEST(ConfigTest, UnknownKeysAreNamed) {
  auto c = ParseConfigYaml("listn: x\ngrpc: {max_msg: 1}\n", "deploy.yaml");
  ASSERT_FALSE(c.ok());
  EXPECT_EQ(c.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(c.status().message(),
              HasSubstr("deploy.yaml: unknown configuration key(s): listn, grpc.max_msg"));
}

TEST(ConfigTest, WrongTypeIsAnError) {
  auto c = ParseConfigYaml("episodes: {capacity: lots}\n", "x.yaml");
  ASSERT_FALSE(c.ok());
  EXPECT_THAT(c.status().message(), HasSubstr("x.yaml"));
}

TEST(ConfigTest, FlagsOverrideAndValidate) {
  Flags flags;
  flags.model_dirs = {"/m"};
  flags.idle_timeout = 1.0;
  flags.max_episodes = 5;
  flags.listen = "127.0.0.1:0";
  auto c = BuildConfig(flags);
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_EQ(c->listen, "127.0.0.1:0");
  EXPECT_DOUBLE_EQ(c->idle_timeout_seconds, 1.0);
  EXPECT_EQ(c->max_episodes, 5);
  EXPECT_EQ(c->metrics_listen, "127.0.0.1:9464");

  flags.max_episodes = 0;
  EXPECT_THAT(BuildConfig(flags).status().message(),
              HasSubstr("episodes.capacity (--max-episodes) must be >= 1, got 0"));
  flags.max_episodes = 5;
  flags.max_message_bytes = 10;
  EXPECT_THAT(BuildConfig(flags).status().message(),
              HasSubstr("grpc.max_message_bytes (--max-message-bytes) must be in"));
  flags.max_message_bytes.reset();
  // Object models are optional (rubid then serves faces and analytics only).
  flags.model_dirs.clear();
  EXPECT_TRUE(BuildConfig(flags).ok());
}

TEST(ConfigTest, FaceNetBackendIsReadAndChecked) {
  auto c = ParseConfigYaml("models: [/m]\nfaces: {net_backend: opencv}\n", "f.yaml");
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_EQ(c->face_net_backend, "opencv");
  EXPECT_TRUE(ValidateConfig(*c).ok());
  EXPECT_EQ(Config{}.face_net_backend, "xnnpack");

  Flags flags;
  flags.model_dirs = {"/m"};
  flags.face_net_backend = "cuda";
  EXPECT_THAT(BuildConfig(flags).status().message(),
              HasSubstr("faces.net_backend (--face-net-backend) \"cuda\" is not one of xnnpack, "
                        "opencv"));
  flags.face_net_backend = "xnnpack";
  auto built = BuildConfig(flags);
  ASSERT_TRUE(built.ok()) << built.status();
  EXPECT_EQ(built->face_net_backend, "xnnpack");
}

TEST(ConfigTest, AuthKeysAndFlags) {
  auto c = ParseConfigYaml(
      "models: [/m]\nauth: {credentials_file: /etc/rubi/creds.yaml, allow_unauthenticated: true}\n",
      "a.yaml");
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_EQ(c->credentials_file, "/etc/rubi/creds.yaml");
  EXPECT_TRUE(c->allow_unauthenticated);
  EXPECT_THAT(ParseConfigYaml("auth: {credentials: x}\n", "a.yaml").status().message(),
              HasSubstr("unknown configuration key(s): auth.credentials"));

  const char* argv[] = {"rubid", "--credentials-file", "/c.yaml", "--allow-unauthenticated",
                        "true",  "--model-dir",        "/m"};
  Flags flags;
  ASSERT_FALSE(ParseFlags(7, const_cast<char**>(argv), &flags).has_value());
  auto built = BuildConfig(flags);
  ASSERT_TRUE(built.ok()) << built.status();
  EXPECT_EQ(built->credentials_file, "/c.yaml");
  EXPECT_TRUE(built->allow_unauthenticated);
}

TEST(ConfigTest, TlsKeysAndFlags) {
  auto c = ParseConfigYaml(
      "models: [/m]\ntls: {cert_file: /etc/rubi/server.crt, key_file: /etc/rubi/server.key, "
      "client_ca_file: /etc/rubi/ca.crt}\n",
      "t.yaml");
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_EQ(c->tls_cert_file, "/etc/rubi/server.crt");
  EXPECT_EQ(c->tls_key_file, "/etc/rubi/server.key");
  EXPECT_EQ(c->tls_client_ca_file, "/etc/rubi/ca.crt");
  EXPECT_TRUE(c->tls_enabled());
  EXPECT_TRUE(ValidateConfig(*c).ok()) << ValidateConfig(*c);
  EXPECT_THAT(ParseConfigYaml("tls: {cert: x}\n", "t.yaml").status().message(),
              HasSubstr("unknown configuration key(s): tls.cert"));

  const char* argv[] = {"rubid",       "--tls-cert-file", "/s.crt", "--tls-key-file",
                        "/s.key",      "--model-dir",     "/m",     "--tls-client-ca-file",
                        "/clients.crt"};
  Flags flags;
  ASSERT_FALSE(ParseFlags(9, const_cast<char**>(argv), &flags).has_value());
  auto built = BuildConfig(flags);
  ASSERT_TRUE(built.ok()) << built.status();
  EXPECT_EQ(built->tls_cert_file, "/s.crt");
  EXPECT_EQ(built->tls_key_file, "/s.key");
  EXPECT_EQ(built->tls_client_ca_file, "/clients.crt");

  Config half;
  half.model_dirs = {"/m"};
  half.tls_cert_file = "/s.crt";
  absl::Status s = ValidateConfig(half);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("tls.cert_file (--tls-cert-file) and tls.key_file "
                                     "(--tls-key-file) go together: cert_file is set, key_file "
                                     "is not"));
  half.tls_cert_file.clear();
  half.tls_client_ca_file = "/ca.crt";
  s = ValidateConfig(half);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("tls.client_ca_file (--tls-client-ca-file) needs "
                                     "tls.cert_file and tls.key_file"));
}

TEST(ConfigTest, TokensInClearOnlyOffLoopbackWithoutTls) {
  Config c;
  c.credentials_file = "/etc/rubi/creds.yaml";
  EXPECT_FALSE(TokensInClear(c));  // loopback
  c.listen = "0.0.0.0:50051";
  EXPECT_TRUE(TokensInClear(c));
  c.tls_cert_file = "/s.crt";
  c.tls_key_file = "/s.key";
  EXPECT_FALSE(TokensInClear(c));
  c.tls_cert_file.clear();
  c.tls_key_file.clear();
  c.credentials_file.clear();
  c.allow_unauthenticated = true;
  EXPECT_FALSE(TokensInClear(c));  // no tokens to leak
}

TEST(ConfigTest, LoopbackRuleForDaemonsWithoutCredentials) {
  for (const char* listen : {"127.0.0.1:50051", "127.1.2.3:0", "[::1]:50051", "localhost:0"}) {
    EXPECT_TRUE(IsLoopbackListen(listen)) << listen;
  }
  for (const char* listen : {"0.0.0.0:50051", "[::]:50051", "10.0.0.5:50051", "127.0.0.1.evil:1",
                             "1127.0.0.1:5", "127.0.0:5", "unix:/tmp/rubi.sock", "rubi:50051"}) {
    EXPECT_FALSE(IsLoopbackListen(listen)) << listen;
  }
  Config c;  // default listen 127.0.0.1:50051, no credentials
  EXPECT_TRUE(ValidateAuthExposure(c).ok());
  c.listen = "0.0.0.0:50051";
  absl::Status s = ValidateAuthExposure(c);
  EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(s.message(), HasSubstr("listen 0.0.0.0:50051 is not a loopback address"));
  EXPECT_THAT(s.message(), HasSubstr("Set auth.credentials_file (--credentials-file"));
  EXPECT_THAT(s.message(), HasSubstr("auth.allow_unauthenticated: true"));
  c.allow_unauthenticated = true;
  EXPECT_TRUE(ValidateAuthExposure(c).ok());
  c.allow_unauthenticated = false;
  c.credentials_file = "/etc/rubi/creds.yaml";
  EXPECT_TRUE(ValidateAuthExposure(c).ok());
}

// A configuration file shipped in the repository (path relative to its root), parsed.
absl::StatusOr<Config> ParseRepoConfig(const std::string& relative) {
  const std::filesystem::path file =
      std::filesystem::path(__FILE__).parent_path().parent_path().parent_path() / relative;
  std::ifstream in(file);
  if (!in.good()) return absl::NotFoundError(file.string());
  std::stringstream text;
  text << in.rdbuf();
  return ParseConfigYaml(text.str(), file.string());
}

// The configuration the container image ships (deploy/docker/rubid.yaml) must stay valid: every
// key known, values in range, and - since it listens on all interfaces - credentials configured.
TEST(ConfigTest, ContainerConfigIsValid) {
  absl::StatusOr<Config> c = ParseRepoConfig("deploy/docker/rubid.yaml");
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_TRUE(ValidateConfig(*c).ok()) << ValidateConfig(*c);
  EXPECT_EQ(c->listen, "0.0.0.0:50051");
  EXPECT_EQ(c->credentials_file, "/etc/rubi/credentials.yaml");
  EXPECT_FALSE(c->store_thumbnails);
  EXPECT_TRUE(ValidateAuthExposure(*c).ok());
  Config open = *c;
  open.credentials_file.clear();
  EXPECT_FALSE(ValidateAuthExposure(open).ok());
  // TLS by default (deploy/docker/README.md "First start" makes the files).
  EXPECT_TRUE(c->tls_enabled());
  EXPECT_EQ(c->tls_cert_file, "/etc/rubi/tls/server.crt");
  EXPECT_EQ(c->tls_key_file, "/etc/rubi/tls/server.key");
  EXPECT_FALSE(TokensInClear(*c));
}

// server/rubid.example.yaml, the documented deployment file, parses and turns TLS on.
TEST(ConfigTest, ExampleConfigParses) {
  absl::StatusOr<Config> c = ParseRepoConfig("server/rubid.example.yaml");
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_TRUE(ValidateConfig(*c).ok()) << ValidateConfig(*c);
  EXPECT_EQ(c->tls_cert_file, "/etc/rubi/server.crt");
  EXPECT_EQ(c->tls_key_file, "/etc/rubi/server.key");
  EXPECT_EQ(c->tls_client_ca_file, "");
  EXPECT_FALSE(TokensInClear(*c));
}

TEST(ConfigTest, StoreBackendKeysAndThePasswordRule) {
  auto c = ParseConfigYaml(
      "models: [models/sim]\nstore:\n  backend: postgres\n  identity_refresh_seconds: 0.5\n"
      "  postgres:\n"
      "    dsn: \"host=db port=5432 dbname=rubi user=rubi\"\n"
      "    password_file: /etc/rubi/pg\n    pool_size: 8\n",
      "test.yaml");
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_EQ(c->store_backend, "postgres");
  EXPECT_EQ(c->postgres_dsn, "host=db port=5432 dbname=rubi user=rubi");
  EXPECT_EQ(c->postgres_password_file, "/etc/rubi/pg");
  EXPECT_EQ(c->postgres_pool_size, 8);
  EXPECT_DOUBLE_EQ(c->identity_refresh_seconds, 0.5);
  EXPECT_TRUE(ValidateConfig(*c).ok());
  EXPECT_THAT(ConfigSummary(*c), HasSubstr("postgres (host=db"));

  auto typo = ParseConfigYaml("store:\n  postgres:\n    passwd: x\n", "test.yaml");
  EXPECT_THAT(typo.status().message(), HasSubstr("store.postgres.passwd"));

  Config bad = *c;
  bad.postgres_dsn = "";
  EXPECT_THAT(ValidateConfig(bad).message(), HasSubstr("store.postgres.dsn"));
  bad = *c;
  bad.store_backend = "mysql";
  EXPECT_THAT(ValidateConfig(bad).message(), HasSubstr("is not one of sqlite, postgres"));
  bad = *c;
  bad.postgres_pool_size = 0;
  EXPECT_THAT(ValidateConfig(bad).message(), HasSubstr("pool_size"));

  EXPECT_TRUE(DsnHasPassword("host=db password=secret"));
  EXPECT_TRUE(DsnHasPassword("password = secret host=db"));
  EXPECT_TRUE(DsnHasPassword("postgresql://rubi:secret@db/rubi"));
  EXPECT_FALSE(DsnHasPassword("host=db dbname=wrong_password user=rubi"));
  EXPECT_FALSE(DsnHasPassword("postgresql://rubi@db/rubi"));
  bad = *c;
  bad.postgres_dsn = "host=db password=secret";
  EXPECT_THAT(ValidateConfig(bad).message(), HasSubstr("must not contain the password"));
}

}  // namespace
}  // namespace rubi::server
