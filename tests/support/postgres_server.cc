#include "tests/support/postgres_server.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <libpq-fe.h>
#include <netinet/in.h>
#include <poll.h>
#include <pwd.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <memory>
#include <thread>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "absl/time/clock.h"
#include "tests/support/process_util.h"

extern char** environ;

namespace rubi::testing {
namespace {

namespace fs = std::filesystem;

constexpr char kDebianBinDir[] = "/usr/lib/postgresql/15/bin";

// Whether 127.0.0.1:`port` can be bound now (with SO_REUSEADDR, as the
// postmaster binds it).
bool PortBindable(int port) {
  int fd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return false;
  int one = 1;
  setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof(one));
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  addr.sin_port = htons(static_cast<uint16_t>(port));
  const bool ok = bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) == 0;
  close(fd);
  return ok;
}

struct RunResult {
  int exit_code = -1;  // -1: killed (timeout) or died by a signal
  bool timed_out = false;
  std::string output;
};

// Runs argv[0] (an absolute path) with `argv`, stdin from /dev/null, stdout
// and stderr captured, in `cwd`, in its own process group (killed as a group
// after `timeout`). LC_ALL=C keeps messages parseable. Safe to call from a
// multi-threaded process: the child only makes async-signal-safe calls
// before execve.
absl::StatusOr<RunResult> RunCommand(const std::vector<std::string>& argv, const std::string& cwd,
                                     absl::Duration timeout) {
  std::vector<char*> args;
  for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  std::vector<std::string> env_storage;
  for (char** e = environ; *e != nullptr; ++e) {
    if (!absl::StartsWith(*e, "LC_ALL=")) env_storage.emplace_back(*e);
  }
  env_storage.emplace_back("LC_ALL=C");
  std::vector<char*> envp;
  for (std::string& e : env_storage) envp.push_back(e.data());
  envp.push_back(nullptr);

  int pipe_fds[2];
  if (pipe2(pipe_fds, O_CLOEXEC) != 0) return ErrnoError("pipe2");
  const int devnull = open("/dev/null", O_RDONLY | O_CLOEXEC);
  if (devnull < 0) {
    absl::Status s = ErrnoError("open /dev/null");
    close(pipe_fds[0]);
    close(pipe_fds[1]);
    return s;
  }
  const pid_t pid = fork();
  if (pid < 0) {
    absl::Status s = ErrnoError("fork");
    close(pipe_fds[0]);
    close(pipe_fds[1]);
    close(devnull);
    return s;
  }
  if (pid == 0) {
    setpgid(0, 0);
    sigset_t none;
    sigemptyset(&none);
    sigprocmask(SIG_SETMASK, &none, nullptr);
    signal(SIGPIPE, SIG_DFL);
    dup2(devnull, STDIN_FILENO);
    dup2(pipe_fds[1], STDOUT_FILENO);
    dup2(pipe_fds[1], STDERR_FILENO);
    // Nothing of the test process (gRPC sockets, other pipes) may leak into
    // pg_ctl and from there into the long-lived postmaster.
    close_range(3, ~0U, 0);
    if (!cwd.empty() && chdir(cwd.c_str()) != 0) _exit(126);
    execve(args[0], args.data(), envp.data());
    _exit(127);
  }
  close(pipe_fds[1]);
  close(devnull);

  RunResult result;
  const absl::Time deadline = absl::Now() + timeout;
  char buf[4096];
  while (true) {
    const int64_t left_ms = absl::ToInt64Milliseconds(deadline - absl::Now());
    if (left_ms <= 0) {
      result.timed_out = true;
      break;
    }
    pollfd pfd{pipe_fds[0], POLLIN, 0};
    const int n = poll(&pfd, 1, static_cast<int>(std::min<int64_t>(left_ms, 1000)));
    if (n < 0 && errno != EINTR) break;
    if (n <= 0) continue;
    const ssize_t got = read(pipe_fds[0], buf, sizeof(buf));
    if (got < 0 && errno == EINTR) continue;
    if (got <= 0) break;  // EOF: the command (and anything it forked with our pipe) is done
    result.output.append(buf, static_cast<size_t>(got));
  }
  close(pipe_fds[0]);
  // The pipe is closed; the command exits now or is killed at the deadline.
  int status = 0;
  while (true) {
    const pid_t w = waitpid(pid, &status, WNOHANG);
    if (w == pid) break;
    if (w < 0 && errno != EINTR) return ErrnoError("waitpid");
    if (result.timed_out || absl::Now() >= deadline) {
      result.timed_out = true;
      kill(-pid, SIGKILL);
      kill(pid, SIGKILL);
      waitpid(pid, &status, 0);
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  result.exit_code = (!result.timed_out && WIFEXITED(status)) ? WEXITSTATUS(status) : -1;
  return result;
}

std::string RandomHex(size_t bytes) {
  std::ifstream in("/dev/urandom", std::ios::binary);
  std::string raw(bytes, '\0');
  in.read(raw.data(), static_cast<std::streamsize>(bytes));
  static constexpr char kHex[] = "0123456789abcdef";
  std::string out;
  for (unsigned char c : raw) {
    out.push_back(kHex[c >> 4]);
    out.push_back(kHex[c & 15]);
  }
  return out;
}

// A postgresql.conf string literal.
std::string ConfQuote(const std::string& s) {
  std::string out = "'";
  for (char c : s) {
    if (c == '\'')
      out += "''";
    else
      out.push_back(c);
  }
  return out + "'";
}

// A libpq connection string value: bare when safe, else single-quoted.
std::string ConnValue(const std::string& v) {
  const bool bare = !v.empty() && v.find_first_of(" '\\\t\n=") == std::string::npos;
  if (bare) return v;
  std::string out = "'";
  for (char c : v) {
    if (c == '\'' || c == '\\') out.push_back('\\');
    out.push_back(c);
  }
  return out + "'";
}

struct PgConnDeleter {
  void operator()(PGconn* c) const { PQfinish(c); }
};
struct PgResultDeleter {
  void operator()(PGresult* r) const { PQclear(r); }
};
using PgConn = std::unique_ptr<PGconn, PgConnDeleter>;
using PgResult = std::unique_ptr<PGresult, PgResultDeleter>;

std::string TrimmedError(const char* msg) {
  std::string s = msg == nullptr ? "" : msg;
  while (!s.empty() && (s.back() == '\n' || s.back() == ' ')) s.pop_back();
  return s;
}

// Processes whose working directory is `dir`. Zombies and other users'
// processes have no readable cwd and are skipped.
std::vector<pid_t> ProcessesInDirectory(const std::string& dir) {
  std::vector<pid_t> out;
  std::error_code ec;
  const fs::path wanted = fs::weakly_canonical(dir, ec);
  if (ec) return out;
  for (const fs::directory_entry& e : fs::directory_iterator("/proc", ec)) {
    const std::string name = e.path().filename().string();
    if (name.empty() || name.find_first_not_of("0123456789") != std::string::npos) continue;
    std::error_code link_ec;
    const fs::path cwd = fs::read_symlink(e.path() / "cwd", link_ec);
    if (!link_ec && cwd == wanted) out.push_back(static_cast<pid_t>(std::stol(name)));
  }
  return out;
}

// Clusters left behind in `parent` by test processes that died without
// running the destructor (crash, ctest timeout): their owner.pid names a
// process that no longer exists. Their servers are killed and their
// directories removed, so crashed runs do not pile up servers.
void ReapOrphanClusters(const fs::path& parent) {
  std::error_code ec;
  for (const fs::directory_entry& e : fs::directory_iterator(parent, ec)) {
    if (!absl::StartsWith(e.path().filename().string(), "rubi_pg_")) continue;
    std::ifstream in(e.path() / "owner.pid");
    long owner = 0;
    if (!(in >> owner) || owner <= 0) continue;  // being set up, or not ours
    if (kill(static_cast<pid_t>(owner), 0) == 0 || errno != ESRCH) continue;  // owner alive
    const std::string data = (e.path() / "data").string();
    for (int i = 0; i < 50; ++i) {
      const std::vector<pid_t> left = ProcessesInDirectory(data);
      if (left.empty()) break;
      for (pid_t pid : left) kill(pid, SIGKILL);
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    std::error_code rm_ec;
    fs::remove_all(e.path(), rm_ec);
  }
}

bool IsAliveNonZombie(pid_t pid) {
  std::ifstream stat("/proc/" + std::to_string(pid) + "/stat");
  std::string content((std::istreambuf_iterator<char>(stat)), {});
  if (content.empty()) return false;
  const size_t paren = content.rfind(')');
  return paren != std::string::npos && paren + 2 < content.size() && content[paren + 2] != 'Z';
}

}  // namespace

bool PostgresTestsDisabled() {
  const char* v = std::getenv("RUBI_SKIP_POSTGRES");
  return v != nullptr && std::string(v) == "1";
}

PostgresServer::PostgresServer(PostgresServerOptions options) : options_(std::move(options)) {}

PostgresServer::~PostgresServer() {
  absl::Status s = Stop();
  if (!s.ok()) std::fprintf(stderr, "PostgresServer: %s\n", s.ToString().c_str());
}

absl::StatusOr<std::unique_ptr<PostgresServer>> PostgresServer::Start(
    PostgresServerOptions options) {
  std::unique_ptr<PostgresServer> server(new PostgresServer(std::move(options)));
  if (absl::Status s = server->Init(); !s.ok()) return s;
  const int attempts = std::max(1, server->options_.port_attempts);
  absl::Status last;
  for (int i = 0; i < attempts; ++i) {
    absl::StatusOr<int> port = PickFreeLoopbackPort();
    if (!port.ok()) return port.status();
    server->port_ = *port;
    if (absl::Status s = server->WriteSettings(); !s.ok()) return s;
    bool address_in_use = false;
    last = server->StartOnce(&address_in_use);
    if (last.ok()) {
      server->running_ = true;
      return server;
    }
    if (!address_in_use) return last;
  }
  return absl::UnavailableError(
      absl::StrCat("no free port after ", attempts, " attempts; last: ", last.message()));
}

absl::Status PostgresServer::Init() {
  // Binaries.
  bin_dir_ = options_.bin_dir;
  if (bin_dir_.empty()) {
    if (access((std::string(kDebianBinDir) + "/initdb").c_str(), X_OK) == 0) {
      bin_dir_ = kDebianBinDir;
    } else {
      for (const char* pg_config : {"/usr/bin/pg_config", "/usr/local/bin/pg_config"}) {
        if (access(pg_config, X_OK) != 0) continue;
        absl::StatusOr<RunResult> r = RunCommand({pg_config, "--bindir"}, "", absl::Seconds(10));
        if (r.ok() && r->exit_code == 0) {
          bin_dir_ = r->output.substr(0, r->output.find('\n'));
          break;
        }
      }
    }
  }
  for (const char* tool : {"initdb", "pg_ctl", "postgres"}) {
    if (bin_dir_.empty() || access((bin_dir_ + "/" + tool).c_str(), X_OK) != 0) {
      return absl::FailedPreconditionError(absl::StrCat(
          "PostgreSQL server binary '", tool, "' not found in '", bin_dir_, "' (expected ",
          kDebianBinDir, "; install postgresql-15: scripts/setup.sh)"));
    }
  }

  // The OS user.
  as_root_ = geteuid() == 0;
  if (as_root_) {
    const passwd* pw = getpwnam(options_.os_user.c_str());
    if (pw == nullptr) {
      return absl::FailedPreconditionError(
          absl::StrCat("running as root and OS user '", options_.os_user,
                       "' does not exist (postgresql-15 creates 'postgres'); the server refuses to "
                       "run as root"));
    }
    server_uid_ = pw->pw_uid;
    server_gid_ = pw->pw_gid;
  } else {
    server_uid_ = geteuid();
    server_gid_ = getegid();
  }

  // The directory.
  std::error_code ec;
  const fs::path parent =
      options_.parent_dir.empty() ? fs::temp_directory_path(ec) : fs::path(options_.parent_dir);
  if (ec) return absl::InternalError(absl::StrCat("temp_directory_path: ", ec.message()));
  ReapOrphanClusters(parent);
  std::string tmpl = (parent / "rubi_pg_XXXXXX").string();
  if (mkdtemp(tmpl.data()) == nullptr) return ErrnoError("mkdtemp " + tmpl);
  dir_ = tmpl;
  {
    std::ofstream owner(dir_ + "/owner.pid");
    owner << getpid() << "\n";
  }
  data_dir_ = dir_ + "/data";
  socket_dir_ = dir_ + "/sock";
  log_path_ = dir_ + "/postgres.log";
  password_file_ = dir_ + "/password";
  if (mkdir(socket_dir_.c_str(), 0700) != 0) return ErrnoError("mkdir " + socket_dir_);
  // unix sockets are limited to 107 bytes: "<sock>/.s.PGSQL.65535".
  if (socket_dir_.size() + 17 > 107) {
    return absl::FailedPreconditionError(
        absl::StrCat("socket directory path too long for a unix socket: ", socket_dir_,
                     " (set PostgresServerOptions::parent_dir or TMPDIR to a shorter directory)"));
  }

  password_ = RandomHex(24);
  {
    const int fd = open(password_file_.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0600);
    if (fd < 0) return ErrnoError("create " + password_file_);
    const std::string line = password_ + "\n";
    const bool ok = write(fd, line.data(), line.size()) == static_cast<ssize_t>(line.size());
    close(fd);
    if (!ok) return ErrnoError("write " + password_file_);
  }
  if (as_root_) {
    for (const std::string& p : {dir_, socket_dir_, password_file_}) {
      if (chown(p.c_str(), server_uid_, server_gid_) != 0) return ErrnoError("chown " + p);
    }
  }

  // initdb: scram-sha-256 over TCP, trust on the private socket. --no-sync
  // only skips flushing the fresh catalog files (tests kill processes, never
  // the kernel); the running server keeps fsync on.
  absl::StatusOr<CommandResult> r =
      RunAsServerUser("initdb",
                      {"-D", data_dir_, "-U", options_.superuser, "--pwfile=" + password_file_,
                       "--auth-host=scram-sha-256", "--auth-local=trust", "-E", "UTF8",
                       "--locale=C", "--no-sync", "--no-instructions"},
                      options_.initdb_timeout);
  if (!r.ok()) return r.status();
  if (r->exit_code != 0) return CommandError("initdb", *r);

  std::ofstream conf(data_dir_ + "/postgresql.conf", std::ios::app);
  conf << "\n# tests/support/postgres_server.cc\ninclude 'rubi_harness.conf'\n";
  conf.close();
  if (!conf) return absl::InternalError("cannot append to " + data_dir_ + "/postgresql.conf");
  return absl::OkStatus();
}

absl::Status PostgresServer::WriteSettings() {
  const std::string path = data_dir_ + "/rubi_harness.conf";
  std::ofstream out(path, std::ios::trunc);
  out << "# Written by tests/support/postgres_server.cc for this test cluster.\n"
      << "listen_addresses = '127.0.0.1'\n"
      << "port = " << port_ << "\n"
      << "unix_socket_directories = " << ConfQuote(socket_dir_) << "\n"
      << "fsync = on\n"
      << "synchronous_commit = on\n"
      << "full_page_writes = on\n"
      // Crash recovery starts by flushing the data directory: one syncfs()
      // instead of an fsync per file (4-7x faster restarts after Kill() on a
      // busy disk here, same durability).
      << "recovery_init_sync_method = syncfs\n"
      << "logging_collector = off\n"
      << "lc_messages = 'C'\n"
      << "shared_buffers = 32MB\n"
      << "max_connections = 100\n";
  for (const std::string& line : options_.extra_config) out << line << "\n";
  out.close();
  if (!out) return absl::InternalError("cannot write " + path);
  if (as_root_ && chown(path.c_str(), server_uid_, server_gid_) != 0) {
    return ErrnoError("chown " + path);
  }
  return absl::OkStatus();
}

absl::StatusOr<PostgresServer::CommandResult> PostgresServer::RunAsServerUser(
    const std::string& binary, const std::vector<std::string>& args, absl::Duration timeout) const {
  std::vector<std::string> argv;
  if (as_root_) {
    std::string runuser;
    for (const char* p : {"/usr/sbin/runuser", "/sbin/runuser", "/usr/bin/runuser"}) {
      if (access(p, X_OK) == 0) {
        runuser = p;
        break;
      }
    }
    if (runuser.empty()) {
      return absl::FailedPreconditionError("running as root but runuser (util-linux) not found");
    }
    argv = {runuser, "-u", options_.os_user, "--"};
  }
  argv.push_back(bin_dir_ + "/" + binary);
  argv.insert(argv.end(), args.begin(), args.end());
  absl::StatusOr<RunResult> r = RunCommand(argv, dir_, timeout);
  if (!r.ok()) return r.status();
  CommandResult out;
  out.exit_code = r->exit_code;
  out.output = std::move(r->output);
  if (r->timed_out)
    out.output += absl::StrCat("\n[killed after ", absl::FormatDuration(timeout), "]");
  return out;
}

absl::Status PostgresServer::CommandError(const std::string& what, const CommandResult& r) const {
  return absl::UnavailableError(
      absl::StrCat(what, " failed (exit ", r.exit_code, "): ", TrimmedError(r.output.c_str()),
                   "\n--- server log tail (", log_path_, ") ---\n", LogTail()));
}

absl::Status PostgresServer::StartOnce(bool* address_in_use) {
  *address_in_use = false;
  // A crashed postmaster that nobody reaped (a container's PID 1 may not)
  // leaves a zombie whose pid still "exists", and the new postmaster would
  // refuse the stale postmaster.pid and socket lock file. Nothing runs in
  // the data directory, so they are stale; the socket directory is ours.
  const std::string pid_file = data_dir_ + "/postmaster.pid";
  if (access(pid_file.c_str(), F_OK) == 0 && ClusterProcesses().empty()) {
    unlink(pid_file.c_str());
    std::error_code ec;
    for (const fs::directory_entry& e : fs::directory_iterator(socket_dir_, ec)) {
      if (absl::StartsWith(e.path().filename().string(), ".s.PGSQL.")) {
        fs::remove(e.path(), ec);
      }
    }
  }
  const size_t log_offset = ReadWholeFile(log_path_).size();
  const int64_t secs = std::max<int64_t>(1, absl::ToInt64Seconds(options_.start_timeout));
  absl::StatusOr<CommandResult> r = RunAsServerUser(
      "pg_ctl", {"-D", data_dir_, "-l", log_path_, "-w", "-t", std::to_string(secs), "-s", "start"},
      options_.start_timeout + absl::Seconds(5));
  if (!r.ok()) return r.status();
  if (r->exit_code == 0) return WaitUntilAccepting(options_.start_timeout);

  const std::string log = ReadWholeFile(log_path_);
  const std::string new_log = log.size() > log_offset ? log.substr(log_offset) : "";
  *address_in_use = absl::StrContains(new_log, "Address already in use");
  // A start that timed out may have left a postmaster behind: never let it
  // outlive the attempt.
  if (PostmasterPid() > 0) StopWithMode("immediate", absl::Seconds(10)).IgnoreError();
  for (pid_t pid : ClusterProcesses()) kill(pid, SIGKILL);
  return CommandError(absl::StrCat("pg_ctl start on port ", port_), *r);
}

absl::Status PostgresServer::WaitUntilAccepting(absl::Duration timeout) {
  const absl::Time deadline = absl::Now() + timeout;
  const std::string port = std::to_string(port_);
  const char* keys[] = {"host", "port", "user", "password", "dbname", "connect_timeout", nullptr};
  const char* values[] = {
      host_.c_str(), port.c_str(), options_.superuser.c_str(), password_.c_str(), "postgres",
      "2",           nullptr};
  std::string last_error;
  while (true) {
    PgConn conn(PQconnectdbParams(keys, values, 0));
    if (conn != nullptr && PQstatus(conn.get()) == CONNECTION_OK) return absl::OkStatus();
    last_error = conn == nullptr ? "out of memory" : TrimmedError(PQerrorMessage(conn.get()));
    if (absl::Now() >= deadline) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return absl::DeadlineExceededError(absl::StrCat(
      "PostgreSQL on ", host_, ":", port_, " did not accept a connection within ",
      absl::FormatDuration(timeout), ": ", last_error, "\n--- server log tail ---\n", LogTail()));
}

absl::Status PostgresServer::StopWithMode(const std::string& mode, absl::Duration timeout) {
  const int64_t secs = std::max<int64_t>(1, absl::ToInt64Seconds(timeout));
  absl::StatusOr<CommandResult> r = RunAsServerUser(
      "pg_ctl", {"-D", data_dir_, "-m", mode, "-w", "-t", std::to_string(secs), "-s", "stop"},
      timeout + absl::Seconds(5));
  if (!r.ok()) return r.status();
  if (r->exit_code != 0) return CommandError("pg_ctl stop -m " + mode, *r);
  return absl::OkStatus();
}

std::string PostgresServer::dsn(const std::string& dbname) const {
  return absl::StrCat("host=", host_, " port=", port_, " user=", ConnValue(options_.superuser),
                      " dbname=", ConnValue(dbname), " connect_timeout=5");
}

absl::StatusOr<std::vector<std::vector<std::string>>> PostgresServer::Execute(
    const std::string& dbname, const std::string& sql) {
  if (stopped_) return absl::FailedPreconditionError("PostgresServer was stopped");
  const std::string port = std::to_string(port_);
  const char* keys[] = {"host", "port", "user", "password", "dbname", "connect_timeout", nullptr};
  const char* values[] = {
      host_.c_str(), port.c_str(), options_.superuser.c_str(), password_.c_str(), dbname.c_str(),
      "5",           nullptr};
  PgConn conn(PQconnectdbParams(keys, values, 0));
  if (conn == nullptr) return absl::ResourceExhaustedError("PQconnectdbParams: out of memory");
  if (PQstatus(conn.get()) != CONNECTION_OK) {
    return absl::UnavailableError(
        absl::StrCat("connect to ", dsn(dbname), ": ", TrimmedError(PQerrorMessage(conn.get()))));
  }
  PgResult res(PQexec(conn.get(), sql.c_str()));
  const ExecStatusType st = res == nullptr ? PGRES_FATAL_ERROR : PQresultStatus(res.get());
  if (st != PGRES_COMMAND_OK && st != PGRES_TUPLES_OK) {
    const char* state = res == nullptr ? nullptr : PQresultErrorField(res.get(), PG_DIAG_SQLSTATE);
    const std::string msg =
        absl::StrCat("SQL failed in ", dbname, " (SQLSTATE ", state == nullptr ? "?" : state,
                     "): ", TrimmedError(PQerrorMessage(conn.get())));
    if (state != nullptr && std::string(state) == "42P04") return absl::AlreadyExistsError(msg);
    if (state != nullptr && std::string(state) == "3D000") return absl::NotFoundError(msg);
    return absl::InternalError(msg);
  }
  std::vector<std::vector<std::string>> rows;
  if (st == PGRES_TUPLES_OK) {
    const int n = PQntuples(res.get());
    const int cols = PQnfields(res.get());
    rows.reserve(static_cast<size_t>(n));
    for (int i = 0; i < n; ++i) {
      std::vector<std::string>& row = rows.emplace_back();
      for (int c = 0; c < cols; ++c) row.emplace_back(PQgetvalue(res.get(), i, c));
    }
  }
  return rows;
}

absl::Status PostgresServer::CreateDatabase(const std::string& name) {
  if (name.empty()) return absl::InvalidArgumentError("empty database name");
  const std::string quoted = absl::StrCat("\"", absl::StrReplaceAll(name, {{"\"", "\"\""}}), "\"");
  return Execute("postgres", "CREATE DATABASE " + quoted).status();
}

absl::Status PostgresServer::DropDatabase(const std::string& name) {
  if (name.empty()) return absl::InvalidArgumentError("empty database name");
  const std::string quoted = absl::StrCat("\"", absl::StrReplaceAll(name, {{"\"", "\"\""}}), "\"");
  return Execute("postgres", "DROP DATABASE IF EXISTS " + quoted + " WITH (FORCE)").status();
}

absl::Status PostgresServer::Restart() {
  if (stopped_) return absl::FailedPreconditionError("PostgresServer was stopped");
  // Stopped or killed: a plain start (which also clears a killed server's
  // stale lock files).
  if (!running_) return StartServer();
  const int64_t secs = std::max<int64_t>(1, absl::ToInt64Seconds(options_.start_timeout));
  absl::StatusOr<CommandResult> r =
      RunAsServerUser("pg_ctl",
                      {"-D", data_dir_, "-l", log_path_, "-m", "fast", "-w", "-t",
                       std::to_string(secs), "-s", "restart"},
                      options_.stop_timeout + options_.start_timeout + absl::Seconds(5));
  if (!r.ok()) return r.status();
  if (r->exit_code != 0) {
    running_ = PostmasterPid() > 0;
    return CommandError("pg_ctl restart", *r);
  }
  running_ = true;
  return WaitUntilAccepting(options_.start_timeout);
}

absl::Status PostgresServer::StopServer() {
  if (stopped_) return absl::FailedPreconditionError("PostgresServer was stopped");
  if (!running_ && ClusterProcesses().empty()) return absl::OkStatus();
  absl::Status s = StopWithMode("fast", options_.stop_timeout);
  if (!s.ok()) s = StopWithMode("immediate", absl::Seconds(10));
  if (!s.ok()) s = Kill();
  running_ = false;
  return s;
}

absl::Status PostgresServer::StartServer() {
  if (stopped_) return absl::FailedPreconditionError("PostgresServer was stopped");
  if (running_) return absl::FailedPreconditionError("the server is already running");
  if (!PortBindable(port_)) {
    return absl::UnavailableError(
        absl::StrCat("port ", port_, " on 127.0.0.1 was taken while the server was down"));
  }
  bool address_in_use = false;
  absl::Status s = StartOnce(&address_in_use);
  running_ = s.ok();
  return s;
}

absl::Status PostgresServer::Kill() {
  if (stopped_) return absl::FailedPreconditionError("PostgresServer was stopped");
  const pid_t postmaster = PostmasterPid();
  if (postmaster > 0 && IsAliveNonZombie(postmaster)) kill(postmaster, SIGKILL);
  running_ = false;
  const absl::Time deadline = absl::Now() + options_.kill_timeout;
  while (true) {
    std::vector<pid_t> left = ClusterProcesses();
    if (left.empty()) return absl::OkStatus();
    if (absl::Now() >= deadline) {
      return absl::DeadlineExceededError(
          absl::StrCat(left.size(), " PostgreSQL processes still alive ",
                       absl::FormatDuration(options_.kill_timeout), " after SIGKILL"));
    }
    // The rest of the cluster dies with it, as in a machine crash (they
    // would notice the postmaster's death on their own, more slowly).
    for (pid_t pid : left) kill(pid, SIGKILL);
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
}

absl::Status PostgresServer::Stop() {
  if (stopped_) return absl::OkStatus();
  absl::Status status;
  if (!data_dir_.empty() && (running_ || !ClusterProcesses().empty())) status = StopServer();
  stopped_ = true;
  running_ = false;
  if (!dir_.empty()) {
    std::error_code ec;
    fs::remove_all(dir_, ec);
    if (ec && status.ok()) status = absl::InternalError("remove " + dir_ + ": " + ec.message());
  }
  return status;
}

pid_t PostgresServer::PostmasterPid() const {
  std::ifstream in(data_dir_ + "/postmaster.pid");
  long pid = 0;
  if (!(in >> pid) || pid <= 0) return -1;
  return static_cast<pid_t>(pid);
}

std::vector<pid_t> PostgresServer::ClusterProcesses() const {
  return ProcessesInDirectory(data_dir_);
}

std::string PostgresServer::LogTail(size_t max_bytes) const {
  const std::string log = ReadWholeFile(log_path_);
  if (log.empty()) return "(empty)";
  return log.size() <= max_bytes ? log : "..." + log.substr(log.size() - max_bytes);
}

}  // namespace rubi::testing
