// The dashboard's web app: the HTML, JS and CSS files of
// client/dashboard/web/, embedded into the binary at build time
// (client/dashboard/embed_web.cmake writes a byte array per file), so
// rubi-dashboard serves them with no file on disk, no CDN and no network.
//
// Contract: the pages talk only to their own origin's /api/* endpoints
// (dashboard_api.h, dashboard_main.cc); they reference no external URL and
// use no inline script or style (the Content-Security-Policy allows only
// 'self'). docs/dashboard.md describes the views and the stable element ids
// the browser test (tests/browser/test_dashboard.py) relies on:
// - login.html: the sign-in view (<body data-view="login">, data-ready =
//   "login" once login.js ran); "@PASSWORD@" in it becomes "on"/"off"
//   (whether the user name form is shown).
// - index.html: the dashboard (<body data-view="dashboard">), served at /
//   when signed in; every other file at /static/<name>.
#ifndef RUBI_CLIENT_DASHBOARD_DASHBOARD_PAGE_H_
#define RUBI_CLIENT_DASHBOARD_DASHBOARD_PAGE_H_

#include <cstddef>
#include <string>
#include <string_view>
#include <vector>

namespace rubi::dashboard {

struct WebFile {
  const char* name;  // path under web/, e.g. "dashboard.js"
  const char* data;
  size_t size;
  std::string_view text() const { return std::string_view(data, size); }
};

// Every embedded file (generated code).
const std::vector<WebFile>& WebFiles();
// The file named `name`, or nullptr.
const WebFile* FindWebFile(std::string_view name);
// The Content-Type served for `name` by its extension (.html, .js, .css,
// .svg, .png; others application/octet-stream).
const char* ContentTypeFor(std::string_view name);

std::string PageHtml();
std::string LoginHtml(bool password);

}  // namespace rubi::dashboard

#endif  // RUBI_CLIENT_DASHBOARD_DASHBOARD_PAGE_H_
