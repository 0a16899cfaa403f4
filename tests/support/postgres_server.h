// A private PostgreSQL 15 server for tests: Debian's postgresql-15 binaries,
// a fresh cluster in a temporary directory, TCP on 127.0.0.1 only.
//
// Contract:
//   - Start() makes a temporary directory (options.parent_dir, default the
//     system temp dir), runs initdb into <dir>/data and starts the server
//     with pg_ctl. The server runs as an unprivileged OS user: when this
//     process is root (PostgreSQL refuses to run as root) every command runs
//     through `runuser -u postgres --` (the user Debian's package creates) and
//     the directory is chowned to it; otherwise as the current user.
//   - Authentication: over TCP only scram-sha-256 for the superuser "rubi",
//     with a random password written to password_file() (0600, the password
//     on its first line: what StoreOptions::postgres_password_file and
//     rubid's --postgres-password-file read). The unix socket (in <dir>/sock,
//     never the system's /var/run/postgresql) trusts local users.
//   - Settings: listen_addresses=127.0.0.1, a port found free by binding
//     127.0.0.1:0 (startup retried on "address already in use"), fsync and
//     synchronous_commit on (durability tests rely on them), the server log
//     in log_path(). The port stays the same across Restart(), StopServer() +
//     StartServer() and Kill() + StartServer().
//   - Start() returns only once a libpq connection with the password
//     succeeds; every call that waits (start, stop, restart, kill) is
//     bounded in time (options) and returns an error instead of hanging.
//     Errors carry the tail of the server log.
//   - The destructor (or Stop()) stops the server (pg_ctl stop -m fast,
//     escalating to immediate and SIGKILL) and removes the directory. A
//     test process that dies without it leaves the server running; the next
//     Start() in the same parent directory kills such orphans (their
//     <dir>/owner.pid names a dead process) and removes their directories.
//   - Threads: the lifecycle calls (Start, Restart, StopServer, StartServer,
//     Kill, Stop) come from one thread; CreateDatabase, DropDatabase,
//     Execute and the accessors may run concurrently with each other (each
//     opens its own connection). GoogleTest-independent; errors are
//     absl::Status values, no exceptions.
//
// Tests that need PostgreSQL must FAIL, not skip, when Start() fails: CI
// installs postgresql-15 (scripts/setup.sh), so a server that cannot start is
// a broken machine or a broken harness. The only way to leave them out is to
// set RUBI_SKIP_POSTGRES=1 explicitly (see PostgresTestsDisabled()).
//
//   ASSERT_FALSE(rubi::testing::PostgresTestsDisabled()) ...;  // or GTEST_SKIP() when it is set
//   auto pg = rubi::testing::PostgresServer::Start({});
//   ASSERT_TRUE(pg.ok()) << pg.status();
//   ASSERT_TRUE((*pg)->CreateDatabase("t_store").ok());
//   options.postgres_dsn = (*pg)->dsn("t_store");
//   options.postgres_password_file = (*pg)->password_file();
#ifndef RUBI_TESTS_SUPPORT_POSTGRES_SERVER_H_
#define RUBI_TESTS_SUPPORT_POSTGRES_SERVER_H_

#include <sys/types.h>

#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/time/time.h"

namespace rubi::testing {

// True when the environment variable RUBI_SKIP_POSTGRES is "1": the only
// accepted reason for a PostgreSQL test to skip instead of failing.
bool PostgresTestsDisabled();

struct PostgresServerOptions {
  // Directory of initdb, pg_ctl and postgres. Empty: /usr/lib/postgresql/15/bin
  // when it exists, else `pg_config --bindir`.
  std::string bin_dir;
  // Where the temporary directory is made. Empty: the system temp dir
  // (TMPDIR or /tmp). When running as root it must be traversable by
  // os_user.
  std::string parent_dir;
  // The OS account that runs the server when this process is root.
  std::string os_user = "postgres";
  // The database superuser (TCP login, password_file()).
  std::string superuser = "rubi";
  // Extra postgresql.conf lines, e.g. "max_connections = 50".
  std::vector<std::string> extra_config;
  // Bounds: initdb; each start / restart until a connection succeeds; each
  // stop; and how long Kill() waits for the cluster's processes to vanish.
  absl::Duration initdb_timeout = absl::Seconds(60);
  absl::Duration start_timeout = absl::Seconds(30);
  absl::Duration stop_timeout = absl::Seconds(30);
  absl::Duration kill_timeout = absl::Seconds(10);
  // Start() picks another port this many times when the chosen one was
  // taken between picking and binding.
  int port_attempts = 5;
};

class PostgresServer {
 public:
  // Makes, initialises and starts a new cluster (see the contract above).
  static absl::StatusOr<std::unique_ptr<PostgresServer>> Start(PostgresServerOptions options = {});

  ~PostgresServer();
  PostgresServer(const PostgresServer&) = delete;
  PostgresServer& operator=(const PostgresServer&) = delete;

  int port() const { return port_; }
  const std::string& host() const { return host_; }
  const std::string& superuser() const { return options_.superuser; }
  // The superuser's password (also the first line of password_file()).
  const std::string& password() const { return password_; }
  // 0600 file holding the password on its first line.
  const std::string& password_file() const { return password_file_; }
  // The temporary directory, the data directory and the server log.
  const std::string& dir() const { return dir_; }
  const std::string& data_dir() const { return data_dir_; }
  const std::string& log_path() const { return log_path_; }
  // A libpq connection string for `dbname`, WITHOUT the password:
  // "host=127.0.0.1 port=N user=rubi dbname=X connect_timeout=5".
  std::string dsn(const std::string& dbname) const;
  // Whether the server is meant to be running (Start / StartServer /
  // Restart succeeded and no StopServer / Kill / Stop since).
  bool running() const { return running_; }

  // CREATE DATABASE `name` (owned by the superuser). ALREADY_EXISTS when
  // it exists; a fresh name per test keeps tests independent.
  absl::Status CreateDatabase(const std::string& name);
  // DROP DATABASE IF EXISTS `name` WITH (FORCE): disconnects its sessions.
  absl::Status DropDatabase(const std::string& name);
  // Runs `sql` as the superuser in `dbname` and returns the rows of its
  // last statement as text (NULL as ""); for tests that inspect or tamper
  // with a database, or end sessions (pg_terminate_backend).
  absl::StatusOr<std::vector<std::vector<std::string>>> Execute(const std::string& dbname,
                                                                const std::string& sql);

  // pg_ctl restart -m fast (a plain start when stopped or killed); returns
  // once connections succeed again. Open connections are closed by the
  // server.
  absl::Status Restart();
  // pg_ctl stop -m fast (data kept); connections then fail until
  // StartServer().
  absl::Status StopServer();
  // Starts the stopped (or killed) server on the same port; returns once
  // connections succeed. UNAVAILABLE when the port was taken meanwhile.
  absl::Status StartServer();
  // A crash: SIGKILL to the postmaster and then to the rest of the
  // cluster's processes (no shutdown checkpoint); returns once they are
  // gone. StartServer() then performs crash recovery from the WAL.
  absl::Status Kill();
  // Stops the server (if running) and removes dir(). Idempotent; the
  // destructor calls it. The object is unusable afterwards.
  absl::Status Stop();

 private:
  explicit PostgresServer(PostgresServerOptions options);

  absl::Status Init();
  absl::Status WriteSettings();
  // pg_ctl start once, on port_; `address_in_use` tells a lost port race.
  absl::Status StartOnce(bool* address_in_use);
  absl::Status WaitUntilAccepting(absl::Duration timeout);
  absl::Status StopWithMode(const std::string& mode, absl::Duration timeout);
  // pg_ctl (or another binary in bin_dir_) as the server's OS user.
  struct CommandResult {
    int exit_code = -1;  // -1: killed after `timeout` or not run
    std::string output;  // stdout + stderr
  };
  absl::StatusOr<CommandResult> RunAsServerUser(const std::string& binary,
                                                const std::vector<std::string>& args,
                                                absl::Duration timeout) const;
  absl::Status CommandError(const std::string& what, const CommandResult& r) const;
  pid_t PostmasterPid() const;
  // Processes whose working directory is data_dir_ (the postmaster chdirs
  // there and every backend inherits it).
  std::vector<pid_t> ClusterProcesses() const;
  std::string LogTail(size_t max_bytes = 4000) const;

  PostgresServerOptions options_;
  std::string bin_dir_;
  bool as_root_ = false;  // commands go through runuser
  uid_t server_uid_ = 0;
  gid_t server_gid_ = 0;
  std::string host_ = "127.0.0.1";
  int port_ = 0;
  std::string dir_, data_dir_, socket_dir_, log_path_, password_file_, password_;
  bool running_ = false;
  bool stopped_ = false;  // Stop() ran
};

}  // namespace rubi::testing

#endif  // RUBI_TESTS_SUPPORT_POSTGRES_SERVER_H_
