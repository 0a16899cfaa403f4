// Helpers for the server tests: temporary directories, object models written
// to disk, a real rubid child process (fork/exec RUBID_PATH, port read from
// --port-file), an in-process RubidServer on 127.0.0.1:0, and a bare HTTP GET
// for /metrics.
#ifndef RUBI_TESTS_SERVER_RUBID_TEST_UTIL_H_
#define RUBI_TESTS_SERVER_RUBID_TEST_UTIL_H_

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "rubi/v1/active_recognition.grpc.pb.h"
#include "tests/unit/test_models.h"

namespace rubi::testing {

namespace fs = std::filesystem;

inline fs::path MakeTempDir(const std::string& prefix) {
  std::string tmpl = (fs::temp_directory_path() / (prefix + "XXXXXX")).string();
  char* made = mkdtemp(tmpl.data());
  EXPECT_NE(made, nullptr);
  return fs::path(tmpl);
}

// Writes the 3-label test model (tests/unit/test_models.h) named `name`.
inline fs::path WriteTestModel(const fs::path& parent, const std::string& name = "test") {
  aor::testing::TestModelSpec spec;
  spec.name = name;
  aor::ObjectModel model = aor::testing::MakeTestModel(spec);
  fs::path dir = parent / name;
  absl::Status s = aor::SaveObjectModel(model, dir, "test model written by rubid_test_util.h\n");
  EXPECT_TRUE(s.ok()) << s;
  return dir;
}

inline std::unique_ptr<v1::ActiveRecognition::Stub> MakeStub(int port) {
  auto channel =
      grpc::CreateChannel("127.0.0.1:" + std::to_string(port), grpc::InsecureChannelCredentials());
  return v1::ActiveRecognition::NewStub(channel);
}

inline void SetDeadline(grpc::ClientContext* ctx, int seconds = 5) {
  ctx->set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(seconds));
}

inline std::optional<int> ReadPortFile(const fs::path& path) {
  std::ifstream in(path);
  int port = 0;
  if (in >> port && port > 0) return port;
  return std::nullopt;
}

// A rubid child process.
class RubidProcess {
 public:
  RubidProcess() : dir_(MakeTempDir("rubid_proc_")) {}
  ~RubidProcess() {
    if (pid_ > 0) {
      kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
    }
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }

  const fs::path& dir() const { return dir_; }
  fs::path stderr_path() const { return dir_ / "stderr.txt"; }

  // Runs RUBID_PATH with `args`; stdout/stderr go to files in dir().
  void Spawn(const std::vector<std::string>& args) {
    std::vector<std::string> argv_s = {RUBID_PATH};
    argv_s.insert(argv_s.end(), args.begin(), args.end());
    pid_ = fork();
    ASSERT_GE(pid_, 0);
    if (pid_ == 0) {
      int err = open(stderr_path().c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      dup2(err, 1);
      dup2(err, 2);
      std::vector<char*> argv;
      for (auto& a : argv_s) argv.push_back(a.data());
      argv.push_back(nullptr);
      execv(argv[0], argv.data());
      _exit(127);
    }
  }

  // Starts rubid on 127.0.0.1:0 (and metrics on 127.0.0.1:0) and waits until
  // it has written its port files. `extra` are further flags.
  void Start(const std::vector<std::string>& extra) {
    std::vector<std::string> args = {
        "--listen",         "127.0.0.1:0", "--port-file",         (dir_ / "port").string(),
        "--metrics-listen", "127.0.0.1:0", "--metrics-port-file", (dir_ / "metrics_port").string()};
    args.insert(args.end(), extra.begin(), extra.end());
    // Keep the store in this test's temp dir, never in the working directory.
    if (std::find(extra.begin(), extra.end(), "--store") == extra.end()) {
      args.insert(args.end(), {"--store", (dir_ / "rubi.db").string()});
    }
    Spawn(args);
    auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
    while (std::chrono::steady_clock::now() < deadline) {
      auto p = ReadPortFile(dir_ / "port");
      auto m = ReadPortFile(dir_ / "metrics_port");
      if (p && m) {
        port_ = *p;
        metrics_port_ = *m;
        return;
      }
      int status = 0;
      if (waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        FAIL() << "rubid exited during startup: " << Stderr();
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    FAIL() << "rubid did not write its port files in 20 s: " << Stderr();
  }

  // Waits up to `timeout` for the process to exit; returns its wait status.
  std::optional<int> WaitExit(std::chrono::milliseconds timeout) {
    auto deadline = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < deadline) {
      int status = 0;
      if (waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        return status;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return std::nullopt;
  }

  void Signal(int sig) { kill(pid_, sig); }
  std::string Stderr() const {
    std::ifstream in(stderr_path());
    return std::string(std::istreambuf_iterator<char>(in), {});
  }
  int port() const { return port_; }
  int metrics_port() const { return metrics_port_; }

 private:
  fs::path dir_;
  pid_t pid_ = -1;
  int port_ = 0;
  int metrics_port_ = 0;
};

// A command's exit status and its stdout + stderr together (the CLIs under test).
struct CommandResult {
  int exit_code = -1;
  std::string output;
};

// Runs `cmd` through /bin/sh.
inline CommandResult RunCommand(const std::string& cmd) {
  CommandResult r;
  FILE* pipe = popen((cmd + " 2>&1").c_str(), "r");
  if (pipe == nullptr) return r;
  std::array<char, 4096> buf;
  size_t n;
  while ((n = fread(buf.data(), 1, buf.size(), pipe)) > 0) r.output.append(buf.data(), n);
  const int status = pclose(pipe);
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

// GET http://127.0.0.1:<port><path>; returns the whole response (headers + body).
inline std::string HttpGet(int port, const std::string& path) {
  int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(port));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0) {
    close(fd);
    return "";
  }
  std::string req = "GET " + path + " HTTP/1.0\r\nHost: 127.0.0.1\r\n\r\n";
  if (write(fd, req.data(), req.size()) != static_cast<ssize_t>(req.size())) {
    close(fd);
    return "";
  }
  std::string out;
  char buf[4096];
  ssize_t n;
  while ((n = read(fd, buf, sizeof(buf))) > 0) out.append(buf, static_cast<size_t>(n));
  close(fd);
  return out;
}

}  // namespace rubi::testing

#endif  // RUBI_TESTS_SERVER_RUBID_TEST_UTIL_H_
