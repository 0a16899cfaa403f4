// rubi-dashboard: serves the teacher's page and its JSON endpoints, behind a
// sign-in with each teacher's own rubid token (docs/dashboard.md).
//
//   rubi-dashboard [--listen 127.0.0.1:8080] [--port-file F] [--target HOST:PORT]
//                  [--https-cert F --https-key F] [--allowed-host NAME[:PORT]]...
//                  [--session-lifetime S] [--session-idle-timeout S] [--timeout S]
//                  [--users-file F] [--tls-ca F] [--tls-cert F --tls-key F]
//                  [--tls-server-name N]
//   rubi-dashboard user-entry --name N --token-file F [--iterations I] < password
//                  prints a --users-file entry (dashboard_users.h)
//
// GET  /                      the dashboard when signed in, else the sign-in view
// GET  /static/<file>         the embedded web app (client/dashboard/web/)
// POST /api/login             {"token": "..."} (or, with --users-file, {"username",
//                             "password"}) -> session cookie + {"csrf_token", ...}
// GET  /api/session           {"csrf_token", "expires_at", ...} or 401
// POST /api/logout            ends the session
// GET  /api/activities        ?classroom=&from=&to=&name=
// GET  /api/rubigram          ?classroom=&from=&to=&weighting=intervals|seconds&min_support=
// GET  /api/preferences       ?classroom=&from=&to=&channel=&threshold=
// GET  /api/timeline          ?classroom=&from=&to=&activity=&channel=&bin=
// POST /api/compare           JSON body (dashboard_api.h)
// GET  /api/people            ?classroom=                 people with role and photo count
// GET  /api/clusters          ?classroom=&min_size=       unknown-face clusters
// GET  /api/person-summary    ?person=&from=&to=&faces=   a child's page
// GET  /api/thumbnail         ?sighting=                  a stored face (image/jpeg)
// POST /api/people/enroll     {"classroom","name","role","photos"} (photos checked one by one)
// POST /api/people/add-photos {"person_id","photos"}
// POST /api/people/delete     {"person_id"}
// POST /api/people/relabel    {"sighting_id","person_id"}
// POST /api/clusters/label    {"classroom","sighting_ids","person_id"|"new_name","role"}
// GET  /healthz               "ok"
//
// Every request: Host in the allow-list (421), Origin, if sent, one of ours
// (403), GET/HEAD/POST only (405), a POST's Content-Type application/json
// (415), at most 256 KiB of body (413; photo uploads 24 MiB). Every /api/ endpoint but login needs
// a live session (401); every POST but login also the session's X-CSRF-Token (403). Each rubid call
// carries the signed-in teacher's own token, so rubid enforces role and classroom scope (its 403s
// pass through).
//
// Listening beyond loopback needs HTTPS (--https-cert/--https-key): without
// it rubi-dashboard exits 1 saying what to add. Port 0 picks a free port;
// --port-file receives the bound port once the server listens (tests read it).
// SIGINT/SIGTERM stop it cleanly. The --tls-* flags (client/tls_flags.h) make
// the channel to rubid TLS.
#include <openssl/ssl.h>
#include <signal.h>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "CLI/CLI.hpp"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "client/dashboard/dashboard_api.h"
#include "client/dashboard/dashboard_guard.h"
#include "client/dashboard/dashboard_page.h"
#include "client/dashboard/dashboard_session.h"
#include "client/dashboard/dashboard_users.h"
#include "client/rubi_client.h"
#include "client/tls_flags.h"
#include "httplib.h"
#include "nlohmann/json.hpp"

namespace {

using json = nlohmann::json;
using rubi::dashboard::DashboardApi;
using rubi::dashboard::HostPolicy;
using rubi::dashboard::HttpReply;
using rubi::dashboard::Query;
using rubi::dashboard::Refusal;
using rubi::dashboard::SessionStore;
using rubi::dashboard::SessionView;
using rubi::dashboard::Users;

constexpr size_t kMaxBody = 256 * 1024;
// Photo uploads (enrol, add photos) are base64 in JSON: 24 MiB per request.
constexpr size_t kMaxPhotoBody = 24 * 1024 * 1024;

bool IsPhotoUpload(const std::string& path) {
  return path == "/api/people/enroll" || path == "/api/people/add-photos";
}

Query ToQuery(const httplib::Request& req) {
  Query q;
  for (const auto& [name, value] : req.params) {
    if (!q.params.emplace(name, value).second && q.repeated.empty()) q.repeated = name;
  }
  return q;
}

void Send(httplib::Response& res, const HttpReply& reply) {
  res.status = reply.status;
  res.set_content(reply.body, reply.content_type);
}

void Refuse(httplib::Response& res, const Refusal& r) {
  Send(res, DashboardApi::Error(r.http_status, r.code, r.message));
}

const std::string* Header(const httplib::Request& req, const char* name) {
  auto it = req.headers.find(name);  // httplib's header map is case-insensitive
  return it == req.headers.end() ? nullptr : &it->second;
}

std::string Rfc3339(absl::Time t) {
  return absl::FormatTime(absl::RFC3339_sec, t, absl::UTCTimeZone());
}

bool SplitHostPort(const std::string& listen, std::string* host, int* port) {
  const size_t colon = listen.rfind(':');
  if (colon == std::string::npos) return false;
  *host = listen.substr(0, colon);
  if (host->size() > 2 && host->front() == '[' && host->back() == ']') {
    *host = host->substr(1, host->size() - 2);
  }
  return !host->empty() && absl::SimpleAtoi(listen.substr(colon + 1), port) && *port >= 0 &&
         *port <= 65535;
}

bool Readable(const std::string& path) { return std::ifstream(path).good(); }

// The routes and their checks; the members outlive the server's threads.
class Dashboard {
 public:
  Dashboard(DashboardApi* api, SessionStore* sessions, const HostPolicy* hosts, Users* users)
      : api_(api), sessions_(sessions), hosts_(hosts), users_(users) {}

  void Install(httplib::Server* server) {
    httplib::Headers headers;
    for (const auto& [k, v] : rubi::dashboard::SecurityHeaders()) headers.emplace(k, v);
    server->set_default_headers(headers);
    // httplib's cap is the photo uploads'; every other POST is held to
    // kMaxBody by its Content-Length before the body is read, and by its size
    // after (a chunked body has none).
    server->set_payload_max_length(kMaxPhotoBody);

    // Header-only checks, before httplib reads a body.
    server->set_pre_routing_handler([this](const httplib::Request& req, httplib::Response& res) {
      std::optional<Refusal> r = rubi::dashboard::CheckMethod(req.method);
      if (!r && req.get_header_value_count("Host") > 1) {
        r = Refusal{421, "MISDIRECTED_REQUEST", "the request has more than one Host header"};
      }
      if (!r) r = hosts_->CheckHost(Header(req, "Host"));
      if (!r) r = hosts_->CheckOrigin(Header(req, "Origin"));
      if (!r) r = rubi::dashboard::CheckJsonBody(req.method, Header(req, "Content-Type"));
      if (!r && !IsPhotoUpload(req.path)) {
        const std::string* length = Header(req, "Content-Length");
        size_t n = 0;
        if (length != nullptr && absl::SimpleAtoi(*length, &n) && n > kMaxBody) {
          r = Refusal{413, "PAYLOAD_TOO_LARGE",
                      absl::StrCat("the request body is larger than the dashboard's limit of ",
                                   kMaxBody / 1024, " KiB")};
        }
      }
      if (!r) return httplib::Server::HandlerResponse::Unhandled;
      Refuse(res, *r);
      res.set_header("Connection", "close");  // the unread body must not become a request
      return httplib::Server::HandlerResponse::Handled;
    });

    server->Get("/", [this](const httplib::Request& req, httplib::Response& res) {
      const bool signed_in = Session(req).has_value();
      if (signed_in) {
        res.set_content(rubi::dashboard::PageHtml(), "text/html; charset=utf-8");
      } else {
        res.set_content(rubi::dashboard::LoginHtml(users_ != nullptr), "text/html; charset=utf-8");
      }
    });
    // Every embedded file of client/dashboard/web/ but the two pages.
    server->Get(R"(/static/([A-Za-z0-9_.-]{1,64}))",
                [](const httplib::Request& req, httplib::Response& res) {
                  const std::string name = req.matches[1];
                  const rubi::dashboard::WebFile* f = rubi::dashboard::FindWebFile(name);
                  if (f == nullptr || name.ends_with(".html")) {
                    Send(res, DashboardApi::Error(404, "NOT_FOUND", "no such file: " + req.path));
                    return;
                  }
                  res.set_content(f->data, f->size, rubi::dashboard::ContentTypeFor(name));
                });
    server->Get("/healthz", [](const httplib::Request&, httplib::Response& res) {
      res.set_content("ok\n", "text/plain");
    });

    server->Post("/api/login",
                 [this](const httplib::Request& req, httplib::Response& res) { Login(req, res); });
    server->Get("/api/session", [this](const httplib::Request& req, httplib::Response& res) {
      std::optional<SessionView> s = RequireSession(req, res);
      if (!s) return;
      Send(res, {200, SessionJson(*s).dump()});
    });
    server->Post("/api/logout", [this](const httplib::Request& req, httplib::Response& res) {
      std::string id;
      std::optional<SessionView> s = RequireSession(req, res, &id);
      if (!s || !RequireCsrf(req, res, *s)) return;
      sessions_->Remove(id);
      res.set_header("Set-Cookie", rubi::dashboard::SessionCookie(hosts_->https(), "", 0));
      Send(res, {200, json{{"signed_out", true}}.dump()});
    });

    Read(server, "/api/activities", &DashboardApi::Activities);
    Read(server, "/api/rubigram", &DashboardApi::RubiGram);
    Read(server, "/api/preferences", &DashboardApi::Preferences);
    Read(server, "/api/timeline", &DashboardApi::Timeline);
    server->Post("/api/compare", [this](const httplib::Request& req, httplib::Response& res) {
      std::optional<SessionView> s = RequireSession(req, res);
      if (!s || !RequireCsrf(req, res, *s)) return;
      if (BodyTooLarge(req, res)) return;
      Send(res, api_->Compare(ToQuery(req), req.body, s->token));
    });
    Read(server, "/api/people", &DashboardApi::People);
    Read(server, "/api/clusters", &DashboardApi::Clusters);
    Read(server, "/api/person-summary", &DashboardApi::PersonSummary);
    Read(server, "/api/thumbnail", &DashboardApi::Thumbnail);
    Write(server, "/api/people/enroll", &DashboardApi::Enroll);
    Write(server, "/api/people/add-photos", &DashboardApi::AddPhotos);
    Write(server, "/api/people/delete", &DashboardApi::DeletePerson);
    Write(server, "/api/people/relabel", &DashboardApi::Relabel);
    Write(server, "/api/clusters/label", &DashboardApi::LabelCluster);

    server->set_error_handler([](const httplib::Request& req, httplib::Response& res) {
      if (!res.body.empty()) return;  // a handler already answered (e.g. 400 JSON)
      std::string code = "INVALID_ARGUMENT", msg = "HTTP " + std::to_string(res.status);
      if (res.status == 404) {
        code = "NOT_FOUND";
        msg = "no such endpoint: " + req.method + " " + req.path;
      } else if (res.status == 413) {
        code = "PAYLOAD_TOO_LARGE";
        msg = absl::StrCat("the request body is larger than the dashboard's limit of ",
                           (IsPhotoUpload(req.path) ? kMaxPhotoBody : kMaxBody) / 1024, " KiB");
      }
      Send(res, DashboardApi::Error(res.status, code, msg));
    });
    // Handlers do not throw; should a library call, answer 500 and keep serving.
    server->set_exception_handler(
        [](const httplib::Request&, httplib::Response& res, std::exception_ptr) {
          Send(res, DashboardApi::Error(500, "INTERNAL", "the dashboard failed on this request"));
        });
  }

 private:
  // A body without Content-Length (chunked) is only capped by httplib at
  // kMaxPhotoBody; every endpoint but the photo uploads holds it to kMaxBody.
  static bool BodyTooLarge(const httplib::Request& req, httplib::Response& res) {
    if (IsPhotoUpload(req.path) || req.body.size() <= kMaxBody) return false;
    Send(res, DashboardApi::Error(413, "PAYLOAD_TOO_LARGE",
                                  absl::StrCat("the request body is larger than the dashboard's "
                                               "limit of ",
                                               kMaxBody / 1024, " KiB")));
    return true;
  }

  using ReadFn = HttpReply (DashboardApi::*)(const Query&, const std::string&) const;
  using WriteFn = HttpReply (DashboardApi::*)(const std::string&, const std::string&) const;

  // A POST with a JSON body: session, CSRF token, then the body's size.
  void Write(httplib::Server* server, const char* path, WriteFn fn) {
    server->Post(path, [this, fn](const httplib::Request& req, httplib::Response& res) {
      std::optional<SessionView> s = RequireSession(req, res);
      if (!s || !RequireCsrf(req, res, *s)) return;
      if (BodyTooLarge(req, res)) return;
      Send(res, (api_->*fn)(req.body, s->token));
    });
  }

  void Read(httplib::Server* server, const char* path, ReadFn fn) {
    server->Get(path, [this, fn](const httplib::Request& req, httplib::Response& res) {
      std::optional<SessionView> s = RequireSession(req, res);
      if (!s) return;
      Send(res, (api_->*fn)(ToQuery(req), s->token));
    });
  }

  std::optional<SessionView> Session(const httplib::Request& req, std::string* id_out = nullptr) {
    const std::string* cookie = Header(req, "Cookie");
    if (cookie == nullptr) return std::nullopt;
    std::string id =
        rubi::dashboard::CookieValue(*cookie, rubi::dashboard::SessionCookieName(hosts_->https()));
    std::optional<SessionView> s = sessions_->Lookup(id, absl::Now());
    if (s && id_out) *id_out = id;
    return s;
  }

  std::optional<SessionView> RequireSession(const httplib::Request& req, httplib::Response& res,
                                            std::string* id_out = nullptr) {
    std::optional<SessionView> s = Session(req, id_out);
    if (!s) {
      Send(res,
           DashboardApi::Error(401, "UNAUTHENTICATED",
                               "sign in first: no session, or it has ended (POST /api/login)"));
    }
    return s;
  }

  bool RequireCsrf(const httplib::Request& req, httplib::Response& res, const SessionView& s) {
    const std::string* presented = Header(req, "X-CSRF-Token");
    if (presented != nullptr && SessionStore::CsrfMatches(s.csrf, *presented)) return true;
    Send(res, DashboardApi::Error(403, "PERMISSION_DENIED",
                                  presented == nullptr
                                      ? "missing X-CSRF-Token header (GET /api/session has it)"
                                      : "X-CSRF-Token does not match this session's"));
    return false;
  }

  json SessionJson(const SessionView& s) const {
    const auto& limits = sessions_->limits();
    return json{{"csrf_token", s.csrf},
                {"user", s.user},
                {"signed_in_at", Rfc3339(s.created)},
                {"expires_at", Rfc3339(s.expires)},
                {"idle_timeout_seconds", absl::ToInt64Seconds(limits.idle)},
                {"lifetime_seconds", absl::ToInt64Seconds(limits.lifetime)}};
  }

  static bool IsString(const json& doc, const char* key) {
    return doc.contains(key) && doc[key].is_string();
  }

  void Login(const httplib::Request& req, httplib::Response& res) {
    if (BodyTooLarge(req, res)) return;
    json doc = json::parse(req.body, nullptr, /*allow_exceptions=*/false);
    const bool by_token = doc.is_object() && doc.size() == 1 && IsString(doc, "token");
    const bool by_password = users_ != nullptr && doc.is_object() && doc.size() == 2 &&
                             IsString(doc, "username") && IsString(doc, "password");
    if (!by_token && !by_password) {
      Send(res, DashboardApi::Error(400, "INVALID_ARGUMENT",
                                    users_ != nullptr
                                        ? "the body must be {\"token\": \"<your rubid token>\"} or "
                                          "{\"username\": \"...\", \"password\": \"...\"}"
                                        : "the body must be {\"token\": \"<your rubid token>\"}"));
      return;
    }
    std::string token, user;
    if (by_token) {
      token = doc["token"].get<std::string>();
    } else {
      user = doc["username"].get<std::string>();
      auto t = users_->Authenticate(user, doc["password"].get<std::string>(), absl::Now());
      if (!t.ok()) {
        const absl::StatusCode code = t.status().code();
        const int http = code == absl::StatusCode::kResourceExhausted ? 429
                         : code == absl::StatusCode::kUnavailable     ? 503
                                                                      : 401;
        std::fprintf(stderr, "rubi-dashboard: password sign-in refused (HTTP %d) from %s\n", http,
                     req.remote_addr.c_str());
        Send(res, DashboardApi::Error(http, absl::StatusCodeToString(code),
                                      std::string(t.status().message())));
        return;
      }
      token = *t;
    }
    // A password sign-in still asks rubid: the stored token may have been revoked.
    HttpReply verdict = api_->VerifyToken(token);
    if (verdict.status != 200) {
      std::fprintf(stderr, "rubi-dashboard: sign-in refused (HTTP %d) from %s\n", verdict.status,
                   req.remote_addr.c_str());
      Send(res, verdict);
      return;
    }
    // A new id on every sign-in (no fixation); a previous session of this browser ends.
    std::string old_id;
    if (Session(req, &old_id)) sessions_->Remove(old_id);
    auto made = sessions_->Create(token, user, absl::Now());
    if (!made.ok()) {
      const bool full = made.status().code() == absl::StatusCode::kResourceExhausted;
      Send(res, DashboardApi::Error(full ? 503 : 500, full ? "RESOURCE_EXHAUSTED" : "INTERNAL",
                                    std::string(made.status().message())));
      return;
    }
    std::fprintf(stderr, "rubi-dashboard: signed in from %s (%zu sessions)\n",
                 req.remote_addr.c_str(), sessions_->size());
    res.set_header("Set-Cookie", rubi::dashboard::SessionCookie(
                                     hosts_->https(), made->id,
                                     absl::ToInt64Seconds(sessions_->limits().lifetime)));
    Send(res, {200, SessionJson(made->view).dump()});
  }

  DashboardApi* api_;
  SessionStore* sessions_;
  const HostPolicy* hosts_;
  Users* users_;  // nullptr without --users-file
};

// `rubi-dashboard user-entry`: the password from stdin (one line), the entry on stdout.
int UserEntry(const std::string& name, const std::string& token_file, int iterations) {
  if (!Readable(token_file)) {
    std::fprintf(stderr, "rubi-dashboard: cannot read --token-file %s\n", token_file.c_str());
    return 2;
  }
  std::string password;
  std::getline(std::cin, password);
  if (!password.empty() && password.back() == '\r') password.pop_back();
  if (password.size() < 12) {
    std::fprintf(stderr, "rubi-dashboard: a password needs at least 12 characters\n");
    return 2;
  }
  auto hash = rubi::dashboard::HashPassword(password, iterations);
  if (!hash.ok()) {
    std::fprintf(stderr, "rubi-dashboard: %s\n", std::string(hash.status().message()).c_str());
    return 2;
  }
  std::printf("%s\n",
              json{{"name", name}, {"password", *hash}, {"token_file", token_file}}.dump().c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  std::string listen = "127.0.0.1:8080", target = "127.0.0.1:50051", port_file;
  std::string https_cert, https_key;
  std::vector<std::string> allowed_hosts;
  double timeout_s = 10.0;
  int64_t lifetime_s = 8 * 3600, idle_s = 30 * 60, max_sessions = 1000;
  std::string users_file;
  CLI::App app{"rubi-dashboard: the teacher's classroom analytics page, behind a sign-in"};
  app.add_option("--listen", listen,
                 "address HOST:PORT (port 0 picks a free one); beyond loopback needs --https-*");
  app.add_option("--port-file", port_file, "write the bound port here once listening");
  app.add_option("--target", target, "rubid's gRPC address");
  app.add_option("--https-cert", https_cert,
                 "PEM certificate chain: serve HTTPS (rubictl tls new-server makes one)");
  app.add_option("--https-key", https_key, "PEM private key of --https-cert");
  app.add_option("--allowed-host", allowed_hosts,
                 "a Host name teachers use, NAME or NAME:PORT (repeatable; the listen address, "
                 "localhost and 127.0.0.1 at the bound port are always allowed)");
  app.add_option("--session-lifetime", lifetime_s,
                 "a session ends this many seconds after sign-in (default 8 h)")
      ->check(CLI::Range(int64_t{60}, int64_t{7 * 24 * 3600}));
  app.add_option("--session-idle-timeout", idle_s,
                 "a session ends after this many seconds without a request (default 30 min)")
      ->check(CLI::Range(int64_t{1}, int64_t{7 * 24 * 3600}));
  app.add_option("--max-sessions", max_sessions, "signed-in sessions held at most")
      ->check(CLI::Range(int64_t{1}, int64_t{1000000}));
  app.add_option("--timeout", timeout_s, "deadline of each rubid call, seconds")
      ->check(CLI::Range(0.1, 600.0));
  app.add_option("--users-file", users_file,
                 "JSON users file: also sign in with user name and password (user-entry)");
  rubi::client::TlsFlags tls_flags;
  rubi::client::AddTlsFlags(&app, &tls_flags);
  std::string entry_name, entry_token_file;
  int entry_iterations = rubi::dashboard::kDefaultPbkdf2Iterations;
  CLI::App* entry = app.add_subcommand(
      "user-entry", "print a --users-file entry; the password is read from stdin (one line)");
  entry->add_option("--name", entry_name, "the user name teachers type")->required();
  entry
      ->add_option("--token-file", entry_token_file,
                   "file with the teacher's rubid token (rubictl credential new --out-token)")
      ->required();
  entry->add_option("--iterations", entry_iterations, "PBKDF2-HMAC-SHA256 iterations")
      ->check(CLI::Range(rubi::dashboard::kMinPbkdf2Iterations, 100000000));
  CLI11_PARSE(app, argc, argv);
  if (entry->parsed()) return UserEntry(entry_name, entry_token_file, entry_iterations);

  std::string host;
  int port = 0;
  if (!SplitHostPort(listen, &host, &port)) {
    std::fprintf(stderr, "rubi-dashboard: --listen '%s' is not HOST:PORT (port 0-65535)\n",
                 listen.c_str());
    return 2;
  }
  if (https_cert.empty() != https_key.empty()) {
    std::fprintf(stderr, "rubi-dashboard: --https-cert and --https-key go together\n");
    return 2;
  }
  const bool https = !https_cert.empty();
  const bool loopback = rubi::dashboard::IsLoopbackHost(host);
  if (!loopback && !https) {
    std::fprintf(stderr,
                 "rubi-dashboard: refusing to listen on %s without HTTPS: it is not a loopback "
                 "address, and teachers' tokens, session cookies and children's data would cross "
                 "the network in clear. Add --https-cert FILE --https-key FILE (rubictl tls "
                 "new-ca, then rubictl tls new-server --host <the name teachers type>), or listen "
                 "on 127.0.0.1.\n",
                 listen.c_str());
    return 1;
  }
  if (https && (!Readable(https_cert) || !Readable(https_key))) {
    std::fprintf(stderr, "rubi-dashboard: cannot read --https-cert %s or --https-key %s\n",
                 https_cert.c_str(), https_key.c_str());
    return 1;
  }
  auto tls = rubi::client::LoadTlsOptions(tls_flags);
  if (!tls.ok()) {
    std::fprintf(stderr, "rubi-dashboard: %s\n", std::string(tls.status().message()).c_str());
    return 2;
  }
  std::unique_ptr<Users> users;
  if (!users_file.empty()) {
    auto loaded = Users::Load(users_file);
    if (!loaded.ok()) {
      std::fprintf(stderr, "rubi-dashboard: %s\n", std::string(loaded.status().message()).c_str());
      return 2;
    }
    users = std::move(*loaded);
  }

  // Signals are taken by one thread with sigwait, because httplib's stop()
  // is not async-signal-safe; block them before any thread starts.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  std::unique_ptr<httplib::Server> server;
  if (https) {
    auto ssl = std::make_unique<httplib::SSLServer>(https_cert.c_str(), https_key.c_str());
    if (!ssl->is_valid()) {
      std::fprintf(stderr,
                   "rubi-dashboard: --https-cert %s / --https-key %s are not a PEM certificate "
                   "and its private key\n",
                   https_cert.c_str(), https_key.c_str());
      return 1;
    }
    SSL_CTX_set_min_proto_version(ssl->ssl_context(), TLS1_2_VERSION);
    server = std::move(ssl);
  } else {
    server = std::make_unique<httplib::Server>();
  }

  if (port == 0) {
    port = server->bind_to_any_port(host);
    if (port <= 0) {
      std::fprintf(stderr, "rubi-dashboard: cannot bind %s\n", listen.c_str());
      return 1;
    }
  } else if (!server->bind_to_port(host, port)) {
    std::fprintf(stderr, "rubi-dashboard: cannot bind %s (in use?)\n", listen.c_str());
    return 1;
  }
  auto hosts = HostPolicy::Make(allowed_hosts, host, port, https);
  if (!hosts.ok()) {
    std::fprintf(stderr, "rubi-dashboard: %s\n", std::string(hosts.status().message()).c_str());
    return 2;
  }

  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(64 * 1024 * 1024);
  // DashboardApi sends the signed-in teacher's token per call; the channel carries none.
  auto channel = rubi::client::MakeChannel(target, args, "", *tls);
  DashboardApi api(channel, std::chrono::milliseconds(static_cast<int64_t>(timeout_s * 1000)));
  SessionStore sessions(
      {absl::Seconds(lifetime_s), absl::Seconds(idle_s), static_cast<size_t>(max_sessions)});
  Dashboard dashboard(&api, &sessions, &*hosts, users.get());
  dashboard.Install(server.get());

  if (!port_file.empty()) {
    const std::string tmp = port_file + ".tmp";
    std::ofstream(tmp) << port << "\n";
    std::rename(tmp.c_str(), port_file.c_str());
  }
  const std::string url =
      absl::StrCat(https ? "https://" : "http://",
                   host.find(':') != std::string::npos ? "[" + host + "]" : host, ":", port, "/");
  std::fprintf(stderr, "rubi-dashboard: %s -> rubid %s%s; sign-in with a teacher's rubid token%s\n",
               url.c_str(), target.c_str(), tls->enabled ? " over TLS" : "",
               users ? absl::StrCat(" or one of ", users->size(), " user names").c_str() : "");
  if (loopback) {
    std::fprintf(stderr,
                 "rubi-dashboard: exposed on loopback only (every user of this machine reaches the "
                 "sign-in page; data only after sign-in)%s\n",
                 https ? "" : "; plain HTTP");
  } else {
    std::fprintf(stderr,
                 "rubi-dashboard: WARNING: exposed to the network on %s over HTTPS: anyone who "
                 "reaches it sees the sign-in page; data only after sign-in, within the teacher's "
                 "rubid scope. Host names answered: %s\n",
                 url.c_str(), absl::StrJoin(hosts->allowed(), ", ").c_str());
  }

  std::thread waiter([&] {
    int sig = 0;
    sigwait(&signals, &sig);
    server->stop();
  });
  const bool clean = server->listen_after_bind();
  // Wakes the waiter when listening ended for another reason than a signal.
  pthread_kill(waiter.native_handle(), SIGTERM);
  waiter.join();
  if (!clean) return 1;
  return 0;
}
