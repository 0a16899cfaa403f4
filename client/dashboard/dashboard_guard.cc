#include "client/dashboard/dashboard_guard.h"

#include <arpa/inet.h>
#include <netinet/in.h>

#include "absl/status/status.h"
#include "absl/strings/ascii.h"
#include "absl/strings/escaping.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"

namespace rubi::dashboard {
namespace {

// A client-supplied value inside a message: escaped and cut.
std::string Shown(absl::string_view value) {
  constexpr size_t kMax = 80;
  std::string out = absl::CHexEscape(value.substr(0, kMax));
  if (value.size() > kMax) out += "...";
  return "'" + out + "'";
}

bool ValidName(absl::string_view host) {
  if (host.empty() || host.size() > 253) return false;
  for (char c : host) {
    if (!absl::ascii_isalnum(static_cast<unsigned char>(c)) && c != '.' && c != '-') return false;
  }
  return true;
}

bool ValidIpv6(absl::string_view inner) {
  in6_addr addr{};
  return !inner.empty() && inner.size() < 64 &&
         inet_pton(AF_INET6, std::string(inner).c_str(), &addr) == 1;
}

}  // namespace

bool IsLoopbackHost(absl::string_view host) {
  std::string h = absl::AsciiStrToLower(host);
  if (h.size() > 2 && h.front() == '[' && h.back() == ']') h = h.substr(1, h.size() - 2);
  if (h == "localhost") return true;
  in_addr v4{};
  if (inet_pton(AF_INET, h.c_str(), &v4) == 1) return (ntohl(v4.s_addr) >> 24) == 127;
  in6_addr v6{};
  if (inet_pton(AF_INET6, h.c_str(), &v6) == 1) return IN6_IS_ADDR_LOOPBACK(&v6);
  return false;
}

absl::StatusOr<std::string> NormalizeHostPort(absl::string_view text, int default_port) {
  const std::string t = absl::AsciiStrToLower(text);
  std::string host;
  absl::string_view rest;
  if (!t.empty() && t.front() == '[') {
    const size_t close = t.find(']');
    if (close == std::string::npos || !ValidIpv6(absl::string_view(t).substr(1, close - 1))) {
      return absl::InvalidArgumentError(absl::StrCat(Shown(text), " is not a [IPv6]:port"));
    }
    host = t.substr(0, close + 1);
    rest = absl::string_view(t).substr(close + 1);
  } else {
    const size_t colon = t.find(':');
    if (colon != std::string::npos && t.find(':', colon + 1) != std::string::npos) {
      return absl::InvalidArgumentError(
          absl::StrCat(Shown(text), ": an IPv6 address needs brackets ([::1]:8080)"));
    }
    host = t.substr(0, colon);
    rest = colon == std::string::npos ? absl::string_view() : absl::string_view(t).substr(colon);
    if (!ValidName(host)) {
      return absl::InvalidArgumentError(
          absl::StrCat(Shown(text), " is not a host name or address"));
    }
  }
  int port = default_port;
  if (!rest.empty()) {
    if (!absl::ConsumePrefix(&rest, ":") || rest.empty() || rest.size() > 5 ||
        !absl::SimpleAtoi(rest, &port) || port < 1 || port > 65535 ||
        rest.find_first_not_of("0123456789") != absl::string_view::npos) {
      return absl::InvalidArgumentError(absl::StrCat(Shown(text), " has no valid port (1-65535)"));
    }
  }
  return absl::StrCat(host, ":", port);
}

absl::StatusOr<HostPolicy> HostPolicy::Make(const std::vector<std::string>& allowed,
                                            const std::string& listen_host, int port, bool https) {
  std::set<std::string> out;
  std::string listen = listen_host;
  if (listen.find(':') != std::string::npos && listen.front() != '[') listen = "[" + listen + "]";
  for (const std::string& name : {listen, std::string("localhost"), std::string("127.0.0.1")}) {
    auto n = NormalizeHostPort(name, port);
    if (n.ok()) out.insert(*n);
  }
  if (IsLoopbackHost(listen_host) && listen_host.find(':') != std::string::npos) {
    out.insert(absl::StrCat("[::1]:", port));
  }
  for (const std::string& name : allowed) {
    auto n = NormalizeHostPort(name, port);
    if (!n.ok()) {
      return absl::InvalidArgumentError(absl::StrCat("--allowed-host: ", n.status().message()));
    }
    out.insert(*n);
  }
  return HostPolicy(std::move(out), https);
}

std::optional<Refusal> HostPolicy::CheckHost(const std::string* host_header) const {
  const std::string allowed = absl::StrJoin(allowed_, ", ");
  if (host_header == nullptr || host_header->empty()) {
    return Refusal{421, "MISDIRECTED_REQUEST",
                   "the request has no Host header; this dashboard answers only for " + allowed};
  }
  auto n = NormalizeHostPort(*host_header, https_ ? 443 : 80);
  if (!n.ok() || !allowed_.count(*n)) {
    return Refusal{
        421, "MISDIRECTED_REQUEST",
        absl::StrCat("Host ", Shown(*host_header), " is not one this dashboard answers for (",
                     allowed, "); add it with --allowed-host if teachers use that name")};
  }
  return std::nullopt;
}

std::optional<Refusal> HostPolicy::CheckOrigin(const std::string* origin_header) const {
  if (origin_header == nullptr) return std::nullopt;
  absl::string_view origin = *origin_header;
  const std::string scheme = https_ ? "https://" : "http://";
  const bool scheme_ok = absl::ConsumePrefix(&origin, scheme);
  auto n = NormalizeHostPort(origin, https_ ? 443 : 80);
  if (!scheme_ok || !n.ok() || !allowed_.count(*n)) {
    return Refusal{403, "PERMISSION_DENIED",
                   absl::StrCat("Origin ", Shown(*origin_header),
                                " is not this dashboard; cross-site requests are refused")};
  }
  return std::nullopt;
}

std::optional<Refusal> CheckMethod(const std::string& method) {
  if (method == "GET" || method == "HEAD" || method == "POST") return std::nullopt;
  return Refusal{405, "METHOD_NOT_ALLOWED",
                 absl::StrCat("method ", Shown(method), " is not served (GET and POST only)")};
}

std::optional<Refusal> CheckJsonBody(const std::string& method, const std::string* content_type) {
  if (method != "POST") return std::nullopt;
  absl::string_view type = content_type == nullptr ? absl::string_view() : *content_type;
  type = type.substr(0, type.find(';'));
  if (absl::AsciiStrToLower(absl::StripAsciiWhitespace(type)) == "application/json") {
    return std::nullopt;
  }
  return Refusal{415, "UNSUPPORTED_MEDIA_TYPE",
                 absl::StrCat("a POST must have Content-Type: application/json (got ",
                              content_type ? Shown(*content_type) : std::string("none"), ")")};
}

std::string CookieValue(absl::string_view cookie_header, absl::string_view name) {
  for (absl::string_view part : absl::StrSplit(cookie_header, ';')) {
    part = absl::StripAsciiWhitespace(part);
    if (absl::ConsumePrefix(&part, name) && absl::ConsumePrefix(&part, "=")) {
      return std::string(part);
    }
  }
  return "";
}

std::string SessionCookieName(bool https) { return https ? "__Host-rubi_session" : "rubi_session"; }

std::string SessionCookie(bool https, const std::string& value, long max_age_seconds) {
  return absl::StrCat(SessionCookieName(https), "=", value,
                      "; Path=/; HttpOnly; SameSite=Strict; Max-Age=", max_age_seconds,
                      https ? "; Secure" : "");
}

std::vector<std::pair<std::string, std::string>> SecurityHeaders() {
  return {
      {"Cache-Control", "no-store"},
      {"X-Content-Type-Options", "nosniff"},
      {"X-Frame-Options", "DENY"},
      {"Referrer-Policy", "no-referrer"},
      {"Cross-Origin-Opener-Policy", "same-origin"},
      {"Cross-Origin-Resource-Policy", "same-origin"},
      {"Content-Security-Policy",
       "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self'; "
       "connect-src 'self'; form-action 'self'; base-uri 'none'; object-src 'none'; "
       "frame-ancestors 'none'"},
  };
}

}  // namespace rubi::dashboard
