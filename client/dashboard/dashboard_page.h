// The dashboard's offline pages: HTML, CSS and JS as strings.
//
// Contract: the pages talk only to their own origin's /api/* endpoints
// (dashboard_api.h, dashboard_main.cc); they reference no external URL and
// use no inline script or style (the Content-Security-Policy allows only
// 'self'), so the HTML loads /static/dashboard.css, /static/dashboard.js and
// /static/login.js.
// - LoginHtml(password): the sign-in view (<body data-view="login">): form
//   #login-form, password input #token, button #sign-in, #login-error; it
//   POSTs {"token": ...} to /api/login as application/json and reloads the
//   same URL on success. With `password` also #password-form (#username,
//   #password, #sign-in-password) posting {"username", "password"}. Sets
//   data-ready="login" once its script ran.
// - PageHtml(): the dashboard (<body data-view="dashboard">). It first reads
//   GET /api/session (the CSRF token for POSTs); then opening
//   /?classroom=C[&from=T&to=T&activity=NAME] loads every view at once and
//   sets <body data-ready="ok"> (or "error" when a view failed) when done,
//   which the browser test waits for. Any 401 reloads (-> sign-in).
//   #logout POSTs /api/logout and reloads. Stable ids for tests: #rubigram
//   (circle.node, line.edge.positive|negative), #prefs-table
//   (tr.pref[data-activity]), #timeline (path.mean, polygon.band),
//   #compare-table (tr.channel), #rubigram-error, #prefs-error.
#ifndef RUBI_CLIENT_DASHBOARD_DASHBOARD_PAGE_H_
#define RUBI_CLIENT_DASHBOARD_DASHBOARD_PAGE_H_

#include <string>

namespace rubi::dashboard {

const char* PageHtml();
std::string LoginHtml(bool password);
const char* PageCss();
const char* PageJs();
const char* LoginJs();

}  // namespace rubi::dashboard

#endif  // RUBI_CLIENT_DASHBOARD_DASHBOARD_PAGE_H_
