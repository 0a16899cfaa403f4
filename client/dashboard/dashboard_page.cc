#include "client/dashboard/dashboard_page.h"

#include <string>

namespace rubi::dashboard {

const WebFile* FindWebFile(std::string_view name) {
  for (const WebFile& f : WebFiles()) {
    if (name == f.name) return &f;
  }
  return nullptr;
}

const char* ContentTypeFor(std::string_view name) {
  auto ends = [&](std::string_view ext) {
    return name.size() >= ext.size() && name.substr(name.size() - ext.size()) == ext;
  };
  if (ends(".html")) return "text/html; charset=utf-8";
  if (ends(".js")) return "text/javascript; charset=utf-8";
  if (ends(".css")) return "text/css; charset=utf-8";
  if (ends(".svg")) return "image/svg+xml";
  if (ends(".png")) return "image/png";
  return "application/octet-stream";
}

std::string PageHtml() {
  const WebFile* f = FindWebFile("index.html");
  return f ? std::string(f->text()) : std::string();
}

std::string LoginHtml(bool password) {
  const WebFile* f = FindWebFile("login.html");
  std::string html = f ? std::string(f->text()) : std::string();
  const std::string marker = "@PASSWORD@";
  if (size_t at = html.find(marker); at != std::string::npos) {
    html.replace(at, marker.size(), password ? "on" : "off");
  }
  return html;
}

}  // namespace rubi::dashboard
