#include "tests/support/haproxy_server.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/time.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <optional>
#include <thread>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "absl/time/clock.h"
#include "tests/support/process_util.h"

extern char** environ;

namespace rubi::testing {
namespace {

namespace fs = std::filesystem;

std::string Tail(const std::string& s, size_t max_bytes = 4000) {
  if (s.empty()) return "(empty)";
  return s.size() <= max_bytes ? s : "..." + s.substr(s.size() - max_bytes);
}

// A connected TCP socket to 127.0.0.1:`port`, or -1.
int ConnectLoopback(int port) {
  int fd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return -1;
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  addr.sin_port = htons(static_cast<uint16_t>(port));
  if (connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0) {
    close(fd);
    return -1;
  }
  return fd;
}

bool Accepts(int port) {
  const int fd = ConnectLoopback(port);
  if (fd < 0) return false;
  close(fd);
  return true;
}

// GET `path` over HTTP/1.0; the body of a 200 response.
absl::StatusOr<std::string> HttpGet(int port, const std::string& path) {
  const int fd = ConnectLoopback(port);
  if (fd < 0) return absl::UnavailableError(absl::StrCat("connect 127.0.0.1:", port, " failed"));
  timeval tv{2, 0};
  setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
  setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof(tv));
  const std::string req = "GET " + path + " HTTP/1.0\r\nHost: 127.0.0.1\r\n\r\n";
  if (send(fd, req.data(), req.size(), MSG_NOSIGNAL) != static_cast<ssize_t>(req.size())) {
    close(fd);
    return absl::UnavailableError("send to the stats listener failed");
  }
  std::string response;
  char buf[8192];
  ssize_t n;
  while ((n = recv(fd, buf, sizeof(buf), 0)) > 0) response.append(buf, static_cast<size_t>(n));
  close(fd);
  const size_t body = response.find("\r\n\r\n");
  if (!absl::StartsWith(response, "HTTP/1.") || response.size() < 12 ||
      response.compare(9, 3, "200") != 0 || body == std::string::npos) {
    return absl::UnavailableError(absl::StrCat("GET ", path, ": ", Tail(response, 300)));
  }
  return response.substr(body + 4);
}

// Forks and execs argv[0] with `envp`, stdin /dev/null, stdout + stderr
// appended to `out_path`, in `cwd`, in its own process group. The child only
// makes async-signal-safe calls before execve.
absl::StatusOr<pid_t> Spawn(const std::vector<std::string>& argv,
                            const std::vector<std::string>& env, const std::string& cwd,
                            const std::string& out_path) {
  std::vector<char*> args;
  for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  std::vector<char*> envp;
  for (const std::string& e : env) envp.push_back(const_cast<char*>(e.c_str()));
  envp.push_back(nullptr);
  const int out = open(out_path.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (out < 0) return ErrnoError("open " + out_path);
  const int devnull = open("/dev/null", O_RDONLY | O_CLOEXEC);
  if (devnull < 0) {
    absl::Status s = ErrnoError("open /dev/null");
    close(out);
    return s;
  }
  const pid_t parent = getpid();
  const pid_t pid = fork();
  if (pid < 0) {
    absl::Status s = ErrnoError("fork");
    close(out);
    close(devnull);
    return s;
  }
  if (pid == 0) {
    setpgid(0, 0);
    // A test process that dies (crash, ctest timeout) takes haproxy along.
    prctl(PR_SET_PDEATHSIG, SIGTERM);
    if (getppid() != parent) _exit(125);
    // A test thread may block signals (gRPC ignores SIGPIPE): haproxy must
    // see SIGTERM and start with default dispositions.
    sigset_t none;
    sigemptyset(&none);
    sigprocmask(SIG_SETMASK, &none, nullptr);
    signal(SIGPIPE, SIG_DFL);
    signal(SIGTERM, SIG_DFL);
    dup2(devnull, STDIN_FILENO);
    dup2(out, STDOUT_FILENO);
    dup2(out, STDERR_FILENO);
    close_range(3, ~0U, 0);
    if (chdir(cwd.c_str()) != 0) _exit(126);
    execve(args[0], args.data(), envp.data());
    _exit(127);
  }
  close(out);
  close(devnull);
  return pid;
}

// Waits up to `timeout` for `pid` to exit; its wait status, or nullopt.
std::optional<int> WaitExit(pid_t pid, absl::Duration timeout) {
  const absl::Time deadline = absl::Now() + timeout;
  while (true) {
    int status = 0;
    const pid_t w = waitpid(pid, &status, WNOHANG);
    if (w == pid) return status;
    if (w < 0 && errno != EINTR) return -1;  // not our child any more
    if (absl::Now() >= deadline) return std::nullopt;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
}

void KillAndReap(pid_t pid) {
  kill(-pid, SIGKILL);
  kill(pid, SIGKILL);
  int status = 0;
  waitpid(pid, &status, 0);
}

}  // namespace

HaproxyServer::HaproxyServer(std::string config_path, std::vector<std::string> backends,
                             HaproxyServerOptions options)
    : config_path_(std::move(config_path)),
      backends_(std::move(backends)),
      options_(std::move(options)) {}

HaproxyServer::~HaproxyServer() {
  absl::Status s = Stop();
  if (!s.ok()) std::fprintf(stderr, "HaproxyServer: %s\n", s.ToString().c_str());
}

absl::StatusOr<std::unique_ptr<HaproxyServer>> HaproxyServer::Start(
    const std::string& config_path, std::vector<std::string> backends,
    HaproxyServerOptions options) {
  std::unique_ptr<HaproxyServer> server(
      new HaproxyServer(config_path, std::move(backends), std::move(options)));
  if (absl::Status s = server->Init(); !s.ok()) return s;
  const int attempts = std::max(1, server->options_.port_attempts);
  absl::Status last;
  for (int i = 0; i < attempts; ++i) {
    absl::StatusOr<int> port = PickFreeLoopbackPort();
    if (!port.ok()) return port.status();
    server->port_ = *port;
    server->stats_port_ = 0;
    if (server->options_.stats) {
      do {
        port = PickFreeLoopbackPort();
        if (!port.ok()) return port.status();
      } while (*port == server->port_);
      server->stats_port_ = *port;
    }
    bool address_in_use = false;
    last = server->StartOnce(&address_in_use);
    if (last.ok()) return server;
    if (!address_in_use) return last;
  }
  return absl::UnavailableError(
      absl::StrCat("no free ports after ", attempts, " attempts; last: ", last.message()));
}

absl::Status HaproxyServer::Init() {
  if (access(options_.binary.c_str(), X_OK) != 0) {
    return absl::FailedPreconditionError(
        absl::StrCat(options_.binary, " not found (install Debian's haproxy: scripts/setup.sh)"));
  }
  std::error_code ec;
  const fs::path config = fs::absolute(config_path_, ec);
  if (ec || !fs::is_regular_file(config, ec)) {
    return absl::NotFoundError(absl::StrCat("HAProxy config not found: ", config_path_));
  }
  config_path_ = config.string();
  if (backends_.empty() || static_cast<int>(backends_.size()) > options_.max_backends) {
    return absl::InvalidArgumentError(
        absl::StrCat("need 1..", options_.max_backends, " backends, got ", backends_.size()));
  }
  for (const std::string& b : backends_) {
    if (b.empty()) return absl::InvalidArgumentError("empty backend address");
  }
  const fs::path parent = fs::temp_directory_path(ec);
  if (ec) return absl::InternalError(absl::StrCat("temp_directory_path: ", ec.message()));
  std::string tmpl = (parent / "rubi_haproxy_XXXXXX").string();
  if (mkdtemp(tmpl.data()) == nullptr) return ErrnoError("mkdtemp " + tmpl);
  dir_ = tmpl;
  log_path_ = dir_ + "/haproxy.log";
  return absl::OkStatus();
}

std::vector<std::string> HaproxyServer::Environment() const {
  std::vector<std::string> env;
  for (char** e = environ; *e != nullptr; ++e) {
    // The caller's own RUBI_LB_* / RUBI_REPLICA_* must not leak into the test.
    if (absl::StartsWith(*e, "RUBI_LB_") || absl::StartsWith(*e, "RUBI_REPLICA_")) continue;
    env.emplace_back(*e);
  }
  env.push_back(absl::StrCat("RUBI_LB_LISTEN=127.0.0.1:", port_));
  for (size_t i = 0; i < backends_.size(); ++i) {
    env.push_back(absl::StrCat("RUBI_REPLICA_", i + 1, "=", backends_[i]));
  }
  env.push_back(stats_port_ > 0 ? absl::StrCat("RUBI_LB_STATS_LISTEN=127.0.0.1:", stats_port_)
                                : std::string("RUBI_LB_STATS_LISTEN="));
  env.insert(env.end(), options_.extra_env.begin(), options_.extra_env.end());
  return env;
}

absl::Status HaproxyServer::StartOnce(bool* address_in_use) {
  *address_in_use = false;
  const std::vector<std::string> env = Environment();

  // The config check first: its errors are precise and come back verbatim.
  const std::string check_log = dir_ + "/check.log";
  unlink(check_log.c_str());
  absl::StatusOr<pid_t> check =
      Spawn({options_.binary, "-c", "-q", "-f", config_path_}, env, dir_, check_log);
  if (!check.ok()) return check.status();
  std::optional<int> check_status = WaitExit(*check, options_.start_timeout);
  if (!check_status) {
    KillAndReap(*check);
    return absl::DeadlineExceededError("haproxy -c did not finish");
  }
  if (!WIFEXITED(*check_status) || WEXITSTATUS(*check_status) != 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "haproxy -c -f ", config_path_, " rejected the config:\n", Tail(ReadWholeFile(check_log))));
  }

  const size_t log_offset = ReadWholeFile(log_path_).size();
  absl::StatusOr<pid_t> pid =
      Spawn({options_.binary, "-db", "-f", config_path_}, env, dir_, log_path_);
  if (!pid.ok()) return pid.status();
  pid_ = *pid;
  const absl::Time deadline = absl::Now() + options_.start_timeout;
  while (true) {
    int status = 0;
    if (waitpid(pid_, &status, WNOHANG) == pid_) {
      pid_ = -1;
      const std::string log = ReadWholeFile(log_path_);
      const std::string mine = log.size() > log_offset ? log.substr(log_offset) : "";
      *address_in_use = absl::StrContains(mine, "Address already in use");
      return absl::UnavailableError(
          absl::StrCat("haproxy exited during startup (status ", status, "):\n", Tail(mine)));
    }
    if (Accepts(port_) && (stats_port_ == 0 || Accepts(stats_port_))) return absl::OkStatus();
    if (absl::Now() >= deadline) {
      KillAndReap(pid_);
      pid_ = -1;
      return absl::DeadlineExceededError(absl::StrCat(
          "haproxy did not accept connections on 127.0.0.1:", port_, " within ",
          absl::FormatDuration(options_.start_timeout), ":\n", Tail(ReadWholeFile(log_path_))));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
}

std::string HaproxyServer::address() const { return absl::StrCat("127.0.0.1:", port_); }

std::string HaproxyServer::stats_address() const {
  return stats_port_ > 0 ? absl::StrCat("127.0.0.1:", stats_port_) : "";
}

std::string HaproxyServer::Log() const { return ReadWholeFile(log_path_); }

absl::StatusOr<std::string> HaproxyServer::StatsCsv() const {
  if (stats_port_ == 0) return absl::FailedPreconditionError("started without a stats listener");
  return HttpGet(stats_port_, "/stats;csv");
}

absl::StatusOr<std::map<std::string, std::string>> HaproxyServer::ServerStates(
    const std::string& backend) const {
  absl::StatusOr<std::string> csv = StatsCsv();
  if (!csv.ok()) return csv.status();
  std::map<std::string, std::string> states;
  int status_col = -1;
  for (absl::string_view line : absl::StrSplit(*csv, '\n')) {
    if (absl::ConsumePrefix(&line, "# ")) {
      std::vector<absl::string_view> names = absl::StrSplit(line, ',');
      for (size_t i = 0; i < names.size(); ++i) {
        if (names[i] == "status") status_col = static_cast<int>(i);
      }
      continue;
    }
    std::vector<absl::string_view> f = absl::StrSplit(line, ',');
    if (status_col < 0 || static_cast<int>(f.size()) <= status_col || f[0] != backend ||
        f[1] == "BACKEND" || f[1] == "FRONTEND") {
      continue;
    }
    states[std::string(f[1])] = std::string(f[static_cast<size_t>(status_col)]);
  }
  if (status_col < 0) return absl::InternalError("stats CSV without a header line");
  return states;
}

absl::Status HaproxyServer::WaitForServerState(const std::string& name, const std::string& state,
                                               absl::Duration timeout,
                                               const std::string& backend) const {
  const absl::Time deadline = absl::Now() + timeout;
  std::string last = "(no stats)";
  while (true) {
    absl::StatusOr<std::map<std::string, std::string>> states = ServerStates(backend);
    if (states.ok()) {
      auto it = states->find(name);
      if (it != states->end() && absl::StartsWith(it->second, state)) return absl::OkStatus();
      std::vector<std::string> parts;
      for (const auto& [server, st] : *states) parts.push_back(server + "=" + st);
      last = absl::StrJoin(parts, " ");
    } else {
      last = states.status().ToString();
    }
    if (absl::Now() >= deadline) {
      return absl::DeadlineExceededError(absl::StrCat(backend, "/", name, " not ", state,
                                                      " within ", absl::FormatDuration(timeout),
                                                      "; states: ", last));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
}

absl::Status HaproxyServer::Stop() {
  if (stopped_) return absl::OkStatus();
  stopped_ = true;
  absl::Status status;
  if (pid_ > 0) {
    kill(pid_, SIGTERM);
    if (!WaitExit(pid_, options_.stop_timeout)) {
      KillAndReap(pid_);
      status = absl::DeadlineExceededError(absl::StrCat(
          "haproxy ignored SIGTERM for ", absl::FormatDuration(options_.stop_timeout), "; killed"));
    }
    pid_ = -1;
  }
  if (!dir_.empty()) {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  return status;
}

}  // namespace rubi::testing
