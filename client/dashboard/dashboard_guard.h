// The dashboard's request checks that need no session: Host and Origin
// against an allow-list, methods, the JSON content type, cookies, and the
// headers every response carries (docs/dashboard.md, "Security model").
// No HTTP library in here, so the rules read (and test) on their own.
//
// Contract:
// - Host names are compared as "host:port", lowercase, IPv6 in brackets; a
//   Host or Origin without a port means the scheme's default (80, 443).
// - CheckHost: a Host header missing, malformed or not in the allow-list ->
//   421 MISDIRECTED (DNS rebinding: a page of evil.example re-pointed at
//   127.0.0.1 still sends Host: evil.example).
// - CheckOrigin: no Origin header passes (curl, same-origin GET navigations);
//   otherwise it must be exactly <our scheme>://<allowed host> -> else 403.
// - CheckMethod: GET, HEAD and POST only -> else 405 (no CORS preflight is
//   ever answered, so a cross-site page cannot send JSON with custom headers).
// - CheckJsonBody: a POST must say Content-Type: application/json (optionally
//   with parameters such as charset) -> else 415; HTML forms and
//   fetch(..., {mode: 'no-cors'}) can only send text/plain, form-urlencoded
//   or multipart.
#ifndef RUBI_CLIENT_DASHBOARD_DASHBOARD_GUARD_H_
#define RUBI_CLIENT_DASHBOARD_DASHBOARD_GUARD_H_

#include <optional>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace rubi::dashboard {

struct Refusal {
  int http_status;
  std::string code;  // canonical code name for the JSON error
  std::string message;
};

// 127.0.0.0/8, ::1 and "localhost".
bool IsLoopbackHost(absl::string_view host);

// "Host[:port]" -> "host:port" (lowercase, default port filled in); an error
// for anything that is not a DNS name, IPv4 address or bracketed IPv6 address
// with an optional port 1-65535.
absl::StatusOr<std::string> NormalizeHostPort(absl::string_view text, int default_port);

class HostPolicy {
 public:
  // `allowed` as given by --allowed-host (a missing port means `port`), plus
  // `listen_host`:port, localhost:port and 127.0.0.1:port.
  static absl::StatusOr<HostPolicy> Make(const std::vector<std::string>& allowed,
                                         const std::string& listen_host, int port, bool https);

  std::optional<Refusal> CheckHost(const std::string* host_header) const;
  std::optional<Refusal> CheckOrigin(const std::string* origin_header) const;
  const std::set<std::string>& allowed() const { return allowed_; }
  bool https() const { return https_; }

 private:
  HostPolicy(std::set<std::string> allowed, bool https)
      : allowed_(std::move(allowed)), https_(https) {}
  std::set<std::string> allowed_;
  bool https_;
};

std::optional<Refusal> CheckMethod(const std::string& method);
std::optional<Refusal> CheckJsonBody(const std::string& method, const std::string* content_type);

// The value of cookie `name` in a Cookie header, or "" when absent.
std::string CookieValue(absl::string_view cookie_header, absl::string_view name);

// The session cookie's name: "__Host-rubi_session" under HTTPS (the browser
// then insists on Secure, Path=/ and no Domain), "rubi_session" over HTTP.
std::string SessionCookieName(bool https);
// Set-Cookie value: HttpOnly, SameSite=Strict, Path=/, Max-Age, Secure under HTTPS.
std::string SessionCookie(bool https, const std::string& value, long max_age_seconds);

// Headers set on every response, errors included.
std::vector<std::pair<std::string, std::string>> SecurityHeaders();

}  // namespace rubi::dashboard

#endif  // RUBI_CLIENT_DASHBOARD_DASHBOARD_GUARD_H_
