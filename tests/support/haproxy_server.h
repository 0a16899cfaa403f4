// HAProxy in front of test replicas: Debian's /usr/sbin/haproxy run in the
// foreground with a real config file (normally deploy/haproxy/haproxy.cfg).
//
// Contract:
//   - The config is used unchanged; everything test-specific reaches it
//     through environment variables it references as "${VAR}":
//       RUBI_LB_LISTEN        127.0.0.1:<free port>   (the front end, address())
//       RUBI_REPLICA_1..N     the given backends, in order ("host:port");
//                             RUBI_REPLICA_<N+1>..3 are unset for the child
//       RUBI_LB_STATS_LISTEN  127.0.0.1:<free port>   (stats_address(); "" when
//                             options.stats is false)
//   - Start() first runs `haproxy -c` (config errors come back verbatim),
//     then `haproxy -db -f <config>` (foreground, no daemon, no master),
//     stdout/stderr (its request log) into log_path(), and returns once the
//     front end (and the stats listener) accept TCP connections. A port lost
//     between picking and binding is retried with new ports. All waits are
//     bounded (options).
//   - Replicas need not be up: HAProxy health-checks them (the config's
//     gRPC health check); WaitForServerState() waits for its verdict.
//   - The destructor (or Stop()) sends SIGTERM, then SIGKILL after
//     options.stop_timeout, reaps the process and removes its temp dir.
//     haproxy also gets SIGTERM when the thread that started it exits
//     (PR_SET_PDEATHSIG: a crashed or timed-out test leaves no proxy
//     behind), so start it from the test's own thread, not a short-lived one.
//   - Not thread-safe; GoogleTest-independent; errors are absl::Status.
//
//   auto lb = rubi::testing::HaproxyServer::Start(
//       RUBI_SOURCE_DIR "/deploy/haproxy/haproxy.cfg", {"127.0.0.1:41001", "127.0.0.1:41002"});
//   ASSERT_TRUE(lb.ok()) << lb.status();
//   auto channel = grpc::CreateChannel((*lb)->address(), grpc::InsecureChannelCredentials());
//   ASSERT_TRUE((*lb)->WaitForServerState("r1", "UP", absl::Seconds(10)).ok());
#ifndef RUBI_TESTS_SUPPORT_HAPROXY_SERVER_H_
#define RUBI_TESTS_SUPPORT_HAPROXY_SERVER_H_

#include <sys/types.h>

#include <map>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/time/time.h"

namespace rubi::testing {

struct HaproxyServerOptions {
  std::string binary = "/usr/sbin/haproxy";  // Debian's package
  // Give the config a stats listener (RUBI_LB_STATS_LISTEN); needed by
  // StatsCsv(), ServerStates() and WaitForServerState().
  bool stats = true;
  // Most RUBI_REPLICA_<n> variables the config knows (deploy/haproxy has 3).
  int max_backends = 3;
  // Further environment for the config ("NAME=value").
  std::vector<std::string> extra_env;
  absl::Duration start_timeout = absl::Seconds(10);
  absl::Duration stop_timeout = absl::Seconds(5);
  int port_attempts = 5;
};

class HaproxyServer {
 public:
  // Starts haproxy with `config_path` in front of `backends` ("host:port",
  // 1..options.max_backends of them).
  static absl::StatusOr<std::unique_ptr<HaproxyServer>> Start(const std::string& config_path,
                                                              std::vector<std::string> backends,
                                                              HaproxyServerOptions options = {});

  ~HaproxyServer();
  HaproxyServer(const HaproxyServer&) = delete;
  HaproxyServer& operator=(const HaproxyServer&) = delete;

  // "127.0.0.1:<port>": what gRPC clients dial.
  std::string address() const;
  int port() const { return port_; }
  // "127.0.0.1:<port>" of /stats, /stats;csv, /metrics, /healthz; "" without.
  std::string stats_address() const;
  const std::vector<std::string>& backends() const { return backends_; }
  const std::string& log_path() const { return log_path_; }
  // haproxy's stdout + stderr so far (startup messages, one line per call).
  std::string Log() const;
  pid_t pid() const { return pid_; }

  // GET /stats;csv from the stats listener.
  absl::StatusOr<std::string> StatsCsv() const;
  // Server name ("r1", "r2", ...) -> status ("UP", "DOWN", "NOLB", "MAINT",
  // "UP 1/2", ...) for `backend` (the config's backend section).
  absl::StatusOr<std::map<std::string, std::string>> ServerStates(
      const std::string& backend = "rubid_replicas") const;
  // Waits until server `name` of `backend` has a status starting with
  // `state` ("UP" / "DOWN"); DEADLINE_EXCEEDED with the last states.
  absl::Status WaitForServerState(const std::string& name, const std::string& state,
                                  absl::Duration timeout,
                                  const std::string& backend = "rubid_replicas") const;

  // SIGTERM, SIGKILL after options.stop_timeout; removes the temp dir.
  // Idempotent; the destructor calls it.
  absl::Status Stop();

 private:
  HaproxyServer(std::string config_path, std::vector<std::string> backends,
                HaproxyServerOptions options);

  absl::Status Init();
  std::vector<std::string> Environment() const;
  // One spawn on port_ / stats_port_; `address_in_use` tells a lost race.
  absl::Status StartOnce(bool* address_in_use);

  std::string config_path_;
  std::vector<std::string> backends_;
  HaproxyServerOptions options_;
  std::string dir_, log_path_;
  int port_ = 0;
  int stats_port_ = 0;
  pid_t pid_ = -1;
  bool stopped_ = false;
};

}  // namespace rubi::testing

#endif  // RUBI_TESTS_SUPPORT_HAPROXY_SERVER_H_
