// Times GetRubiGram's computation on synthetic data: N sightings of P people
// over A activities, seen in cliques so the graph is not trivial. Reports
// (1) building the presence table from (activity, person) pairs - what the
// store's GROUP BY hands over - plus ComputeRubiGram, and (2) the records
// path (BuildPresenceTable over Sighting structs with string ids), each the
// best of --repeats runs. Prints numbers; asserts nothing.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <random>

#include "CLI/CLI.hpp"
#include "absl/strings/str_cat.h"
#include "models/analytics/rubigram.h"

namespace ra = rubi::analytics;

namespace {

template <typename F>
double BestMs(int repeats, F&& f) {
  double best = 1e300;
  for (int r = 0; r < repeats; ++r) {
    const auto t0 = std::chrono::steady_clock::now();
    f();
    const auto t1 = std::chrono::steady_clock::now();
    best = std::min(best, std::chrono::duration<double, std::milli>(t1 - t0).count());
  }
  return best;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"RUBIGram timing on synthetic data"};
  size_t sightings = 1'000'000, people = 28, activities = 10'000;
  int repeats = 5;
  bool records = true;
  app.add_option("--sightings", sightings);
  app.add_option("--people", people);
  app.add_option("--activities", activities);
  app.add_option("--repeats", repeats);
  app.add_flag("!--no-records", records, "skip the Sighting-struct path");
  CLI11_PARSE(app, argc, argv);

  std::mt19937_64 rng(42);
  std::vector<std::string> ids;
  for (size_t p = 0; p < people; ++p) ids.push_back(absl::StrCat("p", p < 10 ? "0" : "", p));
  // Each activity draws a clique of 2-10 people; sightings fall on its members.
  std::vector<std::vector<size_t>> members(activities);
  std::uniform_int_distribution<size_t> size_d(2, std::min<size_t>(10, people));
  std::uniform_int_distribution<size_t> person_d(0, people - 1);
  for (auto& m : members) {
    const size_t k = size_d(rng);
    while (m.size() < k) {
      const size_t p = person_d(rng);
      if (std::find(m.begin(), m.end(), p) == m.end()) m.push_back(p);
    }
  }
  std::uniform_int_distribution<size_t> act_d(0, activities - 1);
  std::vector<std::pair<size_t, size_t>> pairs(sightings);
  for (auto& [a, p] : pairs) {
    a = act_d(rng);
    p = members[a][rng() % members[a].size()];
  }
  std::vector<double> seconds(activities);
  for (auto& s : seconds) s = 60.0 + static_cast<double>(rng() % 540);

  size_t edges = 0;
  const double core_ms = BestMs(repeats, [&] {
    ra::PresenceTable table = *ra::PresenceTable::Create(ids);
    for (double s : seconds) (void)table.AddInterval(s);
    for (const auto& [a, p] : pairs) (void)table.MarkSeen(a, p);
    ra::RubiGram g = ComputeRubiGram(table, {ra::Weighting::kSeconds, 1});
    edges = g.edges.size();
  });
  ra::PresenceTable table = *ra::PresenceTable::Create(ids);
  for (double s : seconds) (void)table.AddInterval(s);
  for (const auto& [a, p] : pairs) (void)table.MarkSeen(a, p);
  const double compute_ms = BestMs(repeats, [&] {
    ra::RubiGram g = ComputeRubiGram(table, {ra::Weighting::kIntervals, 1});
    edges = g.edges.size();
  });
  std::printf("sightings=%zu people=%zu activities=%zu edges=%zu\n", sightings, people, activities,
              edges);
  std::printf("pairs->table + ComputeRubiGram (seconds): %.2f ms (best of %d)\n", core_ms, repeats);
  std::printf("ComputeRubiGram alone (intervals):       %.2f ms\n", compute_ms);

  if (records) {
    const absl::Time t0 = absl::FromUnixSeconds(1'500'000'000);
    std::vector<ra::Activity> acts(activities);
    absl::Time t = t0;
    for (size_t a = 0; a < activities; ++a) {
      acts[a] = {absl::StrCat("a", a),         "c1", "r1", "Game", ra::ActivityKind::kGame, t,
                 t + absl::Seconds(seconds[a])};
      t += absl::Seconds(seconds[a] + 1);
    }
    std::vector<ra::Sighting> sv(sightings);
    for (size_t i = 0; i < sightings; ++i) {
      const auto& [a, p] = pairs[i];
      sv[i].person_id = ids[p];
      sv[i].activity_id = acts[a].id;
      sv[i].time = acts[a].start + absl::Seconds(1);
    }
    const double rec_ms = BestMs(repeats, [&] {
      ra::PresenceTable tab = *ra::BuildPresenceTable(acts, sv, ra::TimeRange{});
      ra::RubiGram g = ComputeRubiGram(tab, {ra::Weighting::kSeconds, 1});
      edges = g.edges.size();
    });
    std::printf("records path (BuildPresenceTable + Compute): %.2f ms\n", rec_ms);
  }
  return 0;
}
