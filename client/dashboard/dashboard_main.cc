// rubi-dashboard: serves the teacher's page and its JSON endpoints.
//
//   rubi-dashboard [--listen 127.0.0.1:8080] [--port-file F] [--target HOST:PORT]
//                  [--token-file F] [--timeout S]
//                  [--tls-ca F] [--tls-cert F --tls-key F] [--tls-server-name N]
//
// GET  /                      the page (dashboard_page.h)
// GET  /api/activities        ?classroom=&from=&to=&name=
// GET  /api/rubigram          ?classroom=&from=&to=&weighting=intervals|seconds&min_support=
// GET  /api/preferences       ?classroom=&from=&to=&channel=&threshold=
// GET  /api/timeline          ?classroom=&from=&to=&activity=&channel=&bin=
// POST /api/compare           JSON body (dashboard_api.h)
// GET  /healthz               "ok"
//
// Port 0 picks a free port; --port-file receives the bound port once the
// server listens (tests read it). SIGINT/SIGTERM stop it cleanly. The
// --tls-* flags (client/tls_flags.h) make the channel to rubid TLS; the page
// itself is plain HTTP, meant for 127.0.0.1 on the teacher's machine.
#include <signal.h>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>

#include "CLI/CLI.hpp"
#include "absl/strings/ascii.h"
#include "absl/strings/numbers.h"
#include "client/dashboard/dashboard_api.h"
#include "client/dashboard/dashboard_page.h"
#include "client/rubi_client.h"
#include "client/tls_flags.h"
#include "httplib.h"

namespace {

using rubi::dashboard::DashboardApi;
using rubi::dashboard::HttpReply;
using rubi::dashboard::Query;

Query ToQuery(const httplib::Request& req) {
  Query q;
  for (const auto& [name, value] : req.params) {
    if (!q.params.emplace(name, value).second && q.repeated.empty()) q.repeated = name;
  }
  return q;
}

void Send(httplib::Response& res, const HttpReply& reply) {
  res.status = reply.status;
  res.set_header("Cache-Control", "no-store");
  res.set_content(reply.body, "application/json");
}

bool SplitHostPort(const std::string& listen, std::string* host, int* port) {
  const size_t colon = listen.rfind(':');
  if (colon == std::string::npos) return false;
  *host = listen.substr(0, colon);
  if (host->size() > 2 && host->front() == '[' && host->back() == ']') {
    *host = host->substr(1, host->size() - 2);
  }
  return absl::SimpleAtoi(listen.substr(colon + 1), port) && *port >= 0 && *port <= 65535;
}

}  // namespace

int main(int argc, char** argv) {
  std::string listen = "127.0.0.1:8080", target = "127.0.0.1:50051", port_file, token_file;
  double timeout_s = 10.0;
  CLI::App app{"rubi-dashboard: the teacher's classroom analytics page, served over HTTP"};
  app.add_option("--listen", listen, "HTTP address HOST:PORT (port 0 picks a free one)");
  app.add_option("--port-file", port_file, "write the bound HTTP port here once listening");
  app.add_option("--target", target, "rubid's gRPC address");
  app.add_option("--token-file", token_file,
                 "file holding the teacher's token, sent as 'authorization: Bearer <token>'");
  app.add_option("--timeout", timeout_s, "deadline of each rubid call, seconds")
      ->check(CLI::Range(0.1, 600.0));
  rubi::client::TlsFlags tls_flags;
  rubi::client::AddTlsFlags(&app, &tls_flags);
  CLI11_PARSE(app, argc, argv);

  std::string host;
  int port = 0;
  if (!SplitHostPort(listen, &host, &port)) {
    std::fprintf(stderr, "rubi-dashboard: --listen '%s' is not HOST:PORT (port 0-65535)\n",
                 listen.c_str());
    return 2;
  }
  auto tls = rubi::client::LoadTlsOptions(tls_flags);
  if (!tls.ok()) {
    std::fprintf(stderr, "rubi-dashboard: %s\n", std::string(tls.status().message()).c_str());
    return 2;
  }
  std::string token;
  if (!token_file.empty()) {
    std::ifstream in(token_file);
    if (!in) {
      std::fprintf(stderr, "rubi-dashboard: cannot read --token-file %s\n", token_file.c_str());
      return 2;
    }
    std::stringstream ss;
    ss << in.rdbuf();
    token = std::string(absl::StripAsciiWhitespace(ss.str()));
    if (token.empty()) {
      std::fprintf(stderr, "rubi-dashboard: --token-file %s is empty\n", token_file.c_str());
      return 2;
    }
  }

  // Signals are taken by one thread with sigwait, because httplib's stop()
  // is not async-signal-safe; block them before any thread starts.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(64 * 1024 * 1024);
  // DashboardApi sends the token per call, so the channel carries none.
  auto channel = rubi::client::MakeChannel(target, args, "", *tls);
  DashboardApi api(channel, token,
                   std::chrono::milliseconds(static_cast<int64_t>(timeout_s * 1000)));

  httplib::Server server;
  server.set_payload_max_length(4 * 1024 * 1024);
  server.Get("/", [](const httplib::Request&, httplib::Response& res) {
    // The page may only talk to its own origin: nothing is fetched from elsewhere.
    res.set_header("Content-Security-Policy",
                   "default-src 'self'; script-src 'self' 'unsafe-inline'; "
                   "style-src 'self' 'unsafe-inline'; img-src 'self' data:");
    res.set_content(rubi::dashboard::PageHtml(), "text/html; charset=utf-8");
  });
  server.Get("/healthz", [](const httplib::Request&, httplib::Response& res) {
    res.set_content("ok\n", "text/plain");
  });
  server.Get("/api/activities", [&](const httplib::Request& req, httplib::Response& res) {
    Send(res, api.Activities(ToQuery(req)));
  });
  server.Get("/api/rubigram", [&](const httplib::Request& req, httplib::Response& res) {
    Send(res, api.RubiGram(ToQuery(req)));
  });
  server.Get("/api/preferences", [&](const httplib::Request& req, httplib::Response& res) {
    Send(res, api.Preferences(ToQuery(req)));
  });
  server.Get("/api/timeline", [&](const httplib::Request& req, httplib::Response& res) {
    Send(res, api.Timeline(ToQuery(req)));
  });
  server.Post("/api/compare", [&](const httplib::Request& req, httplib::Response& res) {
    Send(res, api.Compare(ToQuery(req), req.body));
  });
  server.set_error_handler([](const httplib::Request& req, httplib::Response& res) {
    if (!res.body.empty()) return;  // a handler already answered (e.g. 400 JSON)
    const std::string msg = res.status == 404 ? "no such endpoint: " + req.method + " " + req.path
                                              : "HTTP " + std::to_string(res.status);
    Send(res, DashboardApi::Error(res.status, res.status == 404 ? "NOT_FOUND" : "INVALID_ARGUMENT",
                                  msg));
  });

  if (port == 0) {
    port = server.bind_to_any_port(host);
    if (port <= 0) {
      std::fprintf(stderr, "rubi-dashboard: cannot bind %s\n", listen.c_str());
      return 1;
    }
  } else if (!server.bind_to_port(host, port)) {
    std::fprintf(stderr, "rubi-dashboard: cannot bind %s (in use?)\n", listen.c_str());
    return 1;
  }
  if (!port_file.empty()) {
    const std::string tmp = port_file + ".tmp";
    std::ofstream(tmp) << port << "\n";
    std::rename(tmp.c_str(), port_file.c_str());
  }
  std::fprintf(stderr, "rubi-dashboard: http://%s:%d/ -> rubid %s%s%s\n", host.c_str(), port,
               target.c_str(), tls->enabled ? " over TLS" : "",
               token.empty() ? "" : " (with teacher token)");

  std::thread waiter([&] {
    int sig = 0;
    sigwait(&signals, &sig);
    server.stop();
  });
  const bool clean = server.listen_after_bind();
  // Wakes the waiter when listening ended for another reason than a signal.
  pthread_kill(waiter.native_handle(), SIGTERM);
  waiter.join();
  if (!clean) return 1;
  return 0;
}
