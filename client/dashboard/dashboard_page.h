// The dashboard's single offline web page (HTML, CSS and JS in one string).
//
// Contract: the page talks only to its own origin's /api/* endpoints
// (dashboard_api.h); it references no external URL. Opening
// /?classroom=C[&from=T&to=T&activity=NAME] loads every view at once and sets
// <body data-ready="ok"> (or "error" when a view failed) when done, which the
// browser test waits for. Stable ids for tests: #rubigram (circle.node,
// line.edge.positive|negative), #prefs-table (tr.pref[data-activity]),
// #timeline (path.mean, polygon.band), #compare-table (tr.channel).
#ifndef RUBI_CLIENT_DASHBOARD_DASHBOARD_PAGE_H_
#define RUBI_CLIENT_DASHBOARD_DASHBOARD_PAGE_H_

namespace rubi::dashboard {

const char* PageHtml();

}  // namespace rubi::dashboard

#endif  // RUBI_CLIENT_DASHBOARD_DASHBOARD_PAGE_H_
