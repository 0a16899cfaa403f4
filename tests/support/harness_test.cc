// Tests of the test harnesses themselves (tests/support): a private
// PostgreSQL 15 (create a database, log in with the password file, restart,
// crash and recover) and HAProxy with deploy/haproxy/haproxy.cfg (accepts
// connections, health-checks replicas over gRPC, round robin, episode
// affinity learnt from the `rubi-episode-id` response header, redispatch
// when the owning replica is gone).
//
// The PostgreSQL cases FAIL when the server cannot start; only
// RUBI_SKIP_POSTGRES=1 skips them (postgres_server.h).
#include <arpa/inet.h>
#include <libpq-fe.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <future>
#include <iterator>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "grpcpp/generic/async_generic_service.h"
#include "grpcpp/generic/generic_stub.h"
#include "grpcpp/grpcpp.h"
#include "grpcpp/health_check_service_interface.h"
#include "gtest/gtest.h"
#include "tests/support/haproxy_server.h"
#include "tests/support/postgres_server.h"

#ifndef RUBI_SOURCE_DIR
#error "RUBI_SOURCE_DIR must name the repository (tests/CMakeLists.txt)"
#endif

namespace rubi::testing {
namespace {

constexpr char kHaproxyConfig[] = RUBI_SOURCE_DIR "/deploy/haproxy/haproxy.cfg";

std::string FirstLine(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);
  return line;
}

// A libpq connection from the DSN plus the password file, as rubid's store
// makes it.
struct Conn {
  explicit Conn(const PostgresServer& pg, const std::string& dbname,
                const std::string& password = "") {
    const std::string pw = password.empty() ? FirstLine(pg.password_file()) : password;
    conn = PQconnectdb((pg.dsn(dbname) + " password=" + pw).c_str());
  }
  ~Conn() { PQfinish(conn); }
  bool ok() const { return PQstatus(conn) == CONNECTION_OK; }
  std::string error() const { return PQerrorMessage(conn); }
  // The first value of `sql`'s result, or "ERROR: ..." .
  std::string Query(const std::string& sql) {
    PGresult* r = PQexec(conn, sql.c_str());
    std::string out;
    const ExecStatusType st = PQresultStatus(r);
    if (st == PGRES_TUPLES_OK && PQntuples(r) > 0) out = PQgetvalue(r, 0, 0);
    if (st != PGRES_TUPLES_OK && st != PGRES_COMMAND_OK) out = "ERROR: " + error();
    PQclear(r);
    return out;
  }
  PGconn* conn = nullptr;
};

class PostgresServerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (PostgresTestsDisabled()) GTEST_SKIP() << "RUBI_SKIP_POSTGRES=1";
    auto pg = PostgresServer::Start();
    ASSERT_TRUE(pg.ok()) << pg.status();  // fails, never skips (postgres_server.h)
    pg_ = std::move(*pg);
  }
  std::unique_ptr<PostgresServer> pg_;
};

TEST_F(PostgresServerTest, CreateDatabaseConnectWithPasswordFileRestart) {
  EXPECT_EQ(pg_->host(), "127.0.0.1");
  EXPECT_GT(pg_->port(), 0);
  EXPECT_EQ(pg_->dsn("harness"), absl::StrCat("host=127.0.0.1 port=", pg_->port(),
                                              " user=rubi dbname=harness connect_timeout=5"));
  struct stat st {};
  ASSERT_EQ(stat(pg_->password_file().c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0600u);
  EXPECT_EQ(FirstLine(pg_->password_file()), pg_->password());

  ASSERT_TRUE(pg_->CreateDatabase("harness").ok());
  EXPECT_EQ(pg_->CreateDatabase("harness").code(), absl::StatusCode::kAlreadyExists);
  {
    Conn c(*pg_, "harness");
    ASSERT_TRUE(c.ok()) << c.error();
    EXPECT_EQ(c.Query("CREATE TABLE t (x int); INSERT INTO t VALUES (42)"), "");
    EXPECT_EQ(c.Query("SHOW fsync"), "on");
    EXPECT_EQ(c.Query("SHOW listen_addresses"), "127.0.0.1");
  }
  // TCP logins need the password (scram-sha-256), not just the user name.
  EXPECT_FALSE(Conn(*pg_, "harness", "wrong-password").ok());

  const int port = pg_->port();
  Conn before(*pg_, "harness");
  ASSERT_TRUE(before.ok());
  ASSERT_TRUE(pg_->Restart().ok());
  EXPECT_EQ(pg_->port(), port);
  EXPECT_EQ(before.Query("SELECT 1").rfind("ERROR", 0), 0u);  // the old session is gone
  Conn after(*pg_, "harness");
  ASSERT_TRUE(after.ok()) << after.error();
  EXPECT_EQ(after.Query("SELECT x FROM t"), "42");

  auto rows = pg_->Execute("harness", "SELECT x, x + 1 FROM t");
  ASSERT_TRUE(rows.ok()) << rows.status();
  EXPECT_EQ(*rows, (std::vector<std::vector<std::string>>{{"42", "43"}}));
  EXPECT_EQ(pg_->Execute("no_such_db", "SELECT 1").status().code(), absl::StatusCode::kUnavailable);
}

TEST_F(PostgresServerTest, StopStartAndKillKeepCommittedRows) {
  ASSERT_TRUE(pg_->CreateDatabase("crash").ok());
  ASSERT_TRUE(pg_->Execute("crash", "CREATE TABLE t (x int); INSERT INTO t VALUES (1)").ok());

  ASSERT_TRUE(pg_->StopServer().ok());
  EXPECT_FALSE(pg_->running());
  EXPECT_FALSE(Conn(*pg_, "crash").ok());
  {
    absl::Status s = pg_->StartServer();
    ASSERT_TRUE(s.ok()) << s;
  }
  ASSERT_TRUE(pg_->Execute("crash", "INSERT INTO t VALUES (2)").ok());

  // A committed row survives SIGKILL of the whole cluster (WAL + fsync).
  ASSERT_TRUE(pg_->Kill().ok());
  EXPECT_FALSE(pg_->running());
  EXPECT_FALSE(Conn(*pg_, "crash").ok());
  {
    absl::Status s = pg_->StartServer();
    ASSERT_TRUE(s.ok()) << s;
  }
  std::ifstream log(pg_->log_path());
  const std::string log_text((std::istreambuf_iterator<char>(log)), {});
  EXPECT_NE(log_text.find("automatic recovery in progress"), std::string::npos)
      << "no crash recovery after Kill()";
  auto rows = pg_->Execute("crash", "SELECT count(*), sum(x) FROM t");
  ASSERT_TRUE(rows.ok()) << rows.status();
  EXPECT_EQ(*rows, (std::vector<std::vector<std::string>>{{"2", "3"}}));

  // Restart() after a crash is a plain start.
  ASSERT_TRUE(pg_->Kill().ok());
  {
    absl::Status s = pg_->Restart();
    ASSERT_TRUE(s.ok()) << s;
  }
  EXPECT_TRUE(pg_->running());
  EXPECT_TRUE(Conn(*pg_, "crash").ok());
}

TEST(PostgresServerStopTest, StopRemovesTheDirectory) {
  if (PostgresTestsDisabled()) GTEST_SKIP() << "RUBI_SKIP_POSTGRES=1";
  auto pg = PostgresServer::Start();
  ASSERT_TRUE(pg.ok()) << pg.status();
  const std::string dir = (*pg)->dir();
  ASSERT_TRUE(std::filesystem::exists(dir));
  ASSERT_TRUE((*pg)->Stop().ok());
  EXPECT_FALSE(std::filesystem::exists(dir));
  EXPECT_EQ((*pg)->CreateDatabase("late").code(), absl::StatusCode::kFailedPrecondition);
}

// ---- HAProxy -----------------------------------------------------------------

// A TCP listener that accepts and closes: not a gRPC server.
class ClosingListener {
 public:
  ClosingListener() {
    fd_ = socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    socklen_t len = sizeof(addr);
    bind(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof(addr));
    listen(fd_, 16);
    getsockname(fd_, reinterpret_cast<sockaddr*>(&addr), &len);
    port_ = ntohs(addr.sin_port);
    thread_ = std::thread([this] {
      while (true) {
        const int c = accept(fd_, nullptr, nullptr);
        if (c < 0) return;  // shutdown() below
        close(c);
      }
    });
  }
  ~ClosingListener() {
    shutdown(fd_, SHUT_RDWR);
    thread_.join();
    close(fd_);
  }
  std::string address() const { return absl::StrCat("127.0.0.1:", port_); }

 private:
  int fd_ = -1;
  int port_ = 0;
  std::thread thread_;
};

bool CanConnect(const std::string& address) {
  const int port = std::stoi(address.substr(address.rfind(':') + 1));
  int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  addr.sin_port = htons(static_cast<uint16_t>(port));
  const bool ok = connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) == 0;
  close(fd);
  return ok;
}

TEST(HaproxyServerTest, AcceptsConnectionsAndMarksANonGrpcReplicaDown) {
  ClosingListener listener;
  auto lb = HaproxyServer::Start(kHaproxyConfig, {listener.address()});
  ASSERT_TRUE(lb.ok()) << lb.status();
  EXPECT_TRUE(CanConnect((*lb)->address()));
  auto states = (*lb)->ServerStates();
  ASSERT_TRUE(states.ok()) << states.status();
  EXPECT_EQ(states->size(), 1u);  // r2, r3 are left out when unset
  EXPECT_TRUE(states->count("r1"));
  // The gRPC health check fails against a plain TCP listener.
  absl::Status down = (*lb)->WaitForServerState("r1", "DOWN", absl::Seconds(15));
  EXPECT_TRUE(down.ok()) << down << "\n" << (*lb)->Log();
  const std::string address = (*lb)->address();
  ASSERT_TRUE((*lb)->Stop().ok());
  EXPECT_FALSE(CanConnect(address));
}

TEST(HaproxyServerTest, RejectsBadArguments) {
  EXPECT_EQ(HaproxyServer::Start(kHaproxyConfig, {}).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(HaproxyServer::Start(kHaproxyConfig, {"a:1", "b:2", "c:3", "d:4"}).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(HaproxyServer::Start("/nonexistent/haproxy.cfg", {"127.0.0.1:1"}).status().code(),
            absl::StatusCode::kNotFound);
}

// A gRPC replica stand-in: the default health service (SERVING) and a
// generic service that answers every call with "<name> <episode>", where
// /t.Episodes/Start makes a new episode id and returns it as the
// `rubi-episode-id` initial metadata, like rubid's StartEpisode.
class FakeReplica {
 public:
  explicit FakeReplica(std::string name) : service_(std::move(name)) {
    grpc::EnableDefaultHealthCheckService(true);
    grpc::ServerBuilder builder;
    builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port_);
    builder.RegisterCallbackGenericService(&service_);
    server_ = builder.BuildAndStart();
    server_->GetHealthCheckService()->SetServingStatus(true);
  }
  ~FakeReplica() { Shutdown(); }
  void Shutdown() {
    if (server_) server_->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(1));
    server_.reset();
  }
  void SetServing(bool serving) { server_->GetHealthCheckService()->SetServingStatus(serving); }
  std::string address() const { return absl::StrCat("127.0.0.1:", port_); }

 private:
  class Reactor : public grpc::ServerGenericBidiReactor {
   public:
    Reactor(grpc::GenericCallbackServerContext* ctx, const std::string& name,
            std::atomic<int>* next_id)
        : ctx_(ctx), name_(name), next_id_(next_id) {
      StartRead(&request_);
    }
    void OnReadDone(bool /*ok*/) override {
      std::string episode;
      auto it = ctx_->client_metadata().find("rubi-episode-id");
      if (it != ctx_->client_metadata().end()) episode.assign(it->second.data(), it->second.size());
      if (ctx_->method() == "/t.Episodes/Start") {
        episode = absl::StrCat("ep_", name_, "_", next_id_->fetch_add(1));
        ctx_->AddInitialMetadata("rubi-episode-id", episode);
      }
      grpc::Slice slice(name_ + " " + episode);
      response_ = grpc::ByteBuffer(&slice, 1);
      StartWriteAndFinish(&response_, grpc::WriteOptions(), grpc::Status::OK);
    }
    void OnDone() override { delete this; }

   private:
    grpc::GenericCallbackServerContext* ctx_;
    std::string name_;
    std::atomic<int>* next_id_;
    grpc::ByteBuffer request_, response_;
  };
  class Service : public grpc::CallbackGenericService {
   public:
    explicit Service(std::string name) : name_(std::move(name)) {}
    grpc::ServerGenericBidiReactor* CreateReactor(
        grpc::GenericCallbackServerContext* ctx) override {
      return new Reactor(ctx, name_, &next_id_);
    }

   private:
    std::string name_;
    std::atomic<int> next_id_{1};
  };

  Service service_;
  int port_ = 0;
  std::unique_ptr<grpc::Server> server_;
};

// One call through `stub`; "<replica> <episode>" or "error: ...".
std::string Call(grpc::GenericStub& stub, const std::string& method, const std::string& episode) {
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
  if (!episode.empty()) ctx.AddMetadata("rubi-episode-id", episode);
  grpc::Slice slice(std::string("x"));
  grpc::ByteBuffer request(&slice, 1), response;
  std::promise<grpc::Status> done;
  stub.UnaryCall(&ctx, method, grpc::StubOptions(), &request, &response,
                 [&done](grpc::Status s) { done.set_value(std::move(s)); });
  const grpc::Status status = done.get_future().get();
  if (!status.ok()) return "error: " + status.error_message();
  std::vector<grpc::Slice> slices;
  if (!response.Dump(&slices).ok()) return "error: dump";
  std::string out;
  for (const grpc::Slice& s : slices)
    out.append(reinterpret_cast<const char*>(s.begin()), s.size());
  return out;
}

std::string ReplicaOf(const std::string& reply) { return reply.substr(0, reply.find(' ')); }

TEST(HaproxyServerTest, GrpcRoundRobinEpisodeAffinityAndRedispatch) {
  FakeReplica a("A"), b("B");
  auto lb = HaproxyServer::Start(kHaproxyConfig, {a.address(), b.address()});
  ASSERT_TRUE(lb.ok()) << lb.status();
  for (const char* r : {"r1", "r2"}) {
    absl::Status up = (*lb)->WaitForServerState(r, "UP", absl::Seconds(10));
    ASSERT_TRUE(up.ok()) << up;
  }
  auto channel = grpc::CreateChannel((*lb)->address(), grpc::InsecureChannelCredentials());
  grpc::GenericStub stub(channel);

  // Calls without an episode id alternate between the replicas, even on
  // one HTTP/2 connection.
  std::set<std::string> seen;
  for (int i = 0; i < 4; ++i) seen.insert(ReplicaOf(Call(stub, "/t.Any/Call", "")));
  EXPECT_EQ(seen, (std::set<std::string>{"A", "B"}));

  // Every call of an episode reaches the replica that started it.
  const std::string start = Call(stub, "/t.Episodes/Start", "");
  ASSERT_NE(start.rfind("error", 0), 0u) << start;
  const std::string owner = ReplicaOf(start);
  const std::string episode = start.substr(start.find(' ') + 1);
  for (int i = 0; i < 6; ++i) {
    EXPECT_EQ(Call(stub, "/t.Episodes/Observe", episode), owner + " " + episode);
  }

  // The owner dies: its episode's calls go to the other replica at once
  // (which, in rubid, answers NOT_FOUND), before any health check notices.
  (owner == "A" ? a : b).Shutdown();
  const std::string other = owner == "A" ? "B" : "A";
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(Call(stub, "/t.Episodes/Observe", episode), other + " " + episode) << (*lb)->Log();
  }
  absl::Status down =
      (*lb)->WaitForServerState(owner == "A" ? "r1" : "r2", "DOWN", absl::Seconds(15));
  EXPECT_TRUE(down.ok()) << down;
}

TEST(HaproxyServerTest, NotServingReplicaIsTakenOutOfRotation) {
  FakeReplica a("A"), b("B");
  auto lb = HaproxyServer::Start(kHaproxyConfig, {a.address(), b.address()});
  ASSERT_TRUE(lb.ok()) << lb.status();
  b.SetServing(false);  // what rubid does while it shuts down
  absl::Status down = (*lb)->WaitForServerState("r2", "DOWN", absl::Seconds(15));
  ASSERT_TRUE(down.ok()) << down;
  EXPECT_TRUE((*lb)->WaitForServerState("r1", "UP", absl::Seconds(1)).ok());
  auto channel = grpc::CreateChannel((*lb)->address(), grpc::InsecureChannelCredentials());
  grpc::GenericStub stub(channel);
  for (int i = 0; i < 4; ++i) EXPECT_EQ(ReplicaOf(Call(stub, "/t.Any/Call", "")), "A");
}

}  // namespace
}  // namespace rubi::testing
