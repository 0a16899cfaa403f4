// Benchmark runs, tables and plots.
#include "models/aor_learn/eval.h"

#include <cmath>
#include <fstream>
#include <random>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_replace.h"
#include "models/aor/episode.h"
#include "models/aor_learn/observation.h"
#include "opencv2/imgcodecs.hpp"
#include "opencv2/imgproc.hpp"

namespace rubi::aor::learn {

// Test-frame beliefs through the model directory's image classifier.
absl::StatusOr<std::vector<BeliefTrack>> TestBeliefs(const TrackDataset& ds,
                                                     const std::filesystem::path& dir) {
  absl::StatusOr<std::unique_ptr<ObservationModelRuntime>> rt =
      ObservationModelRuntime::Create(dir);
  if (!rt.ok()) return rt.status();
  std::vector<BeliefTrack> out;
  for (const auto& t : ds.tracks) {
    if (t.split != Split::kTest) continue;
    BeliefTrack bt;
    bt.id = t.id;
    bt.label = t.label;
    bt.arm = t.arm;
    for (const auto& f : t.frames) {
      absl::StatusOr<cv::Mat> img = LoadFrameImage(ds, f);
      if (!img.ok()) return img.status();
      absl::StatusOr<std::vector<float>> b = (*rt)->BeliefFromImage(*img, f.bbox);
      if (!b.ok()) return b.status();
      bt.frames.push_back({f.angle, *b});
    }
    out.push_back(std::move(bt));
  }
  return out;
}

EvalRow Row(std::string name, std::shared_ptr<const ObjectModel> model,
            const std::vector<BeliefTrack>* test, std::string policy, BeliefUpdateKind update,
            bool non_repeated) {
  EvalRow r;
  r.name = std::move(name);
  r.model = std::move(model);
  r.test = test;
  r.policy = std::move(policy);
  r.update = update;
  r.non_repeated = non_repeated;
  return r;
}

absl::StatusOr<EvalResult> Evaluate(const EvalRow& row, Arm arm, int max_actions, int seeds) {
  EvalResult res;
  res.name = row.name;
  res.arm = static_cast<int>(arm);
  const bool seeded = row.policy == "random" || row.random_views;
  res.learned = row.model->learned_policies.count(row.policy) > 0;
  res.seeds = seeded ? seeds : 1;
  std::vector<std::vector<double>> acc(res.seeds, std::vector<double>(max_actions + 1, 0.0));
  res.action_share.assign(max_actions, std::vector<double>(row.model->actions.size(), 0.0));
  for (int s = 0; s < res.seeds; ++s) {
    int starts = 0;
    uint64_t k = 0;
    for (const BeliefTrack& t : *row.test) {
      if (t.arm != arm) continue;
      if (!row.object_mask.empty() && !row.object_mask[t.label]) continue;
      for (const BeliefFrame& f0 : t.frames) {
        EpisodeOptions eo;
        eo.arm = arm;
        eo.policy = row.policy;
        eo.belief_update = row.update;
        eo.max_steps = max_actions + 1;
        eo.seed = static_cast<uint64_t>(s + 1) * 1000003ULL + (k++);
        eo.non_repeated_visits = row.non_repeated;
        eo.initial_angle = f0.angle;
        absl::StatusOr<std::unique_ptr<Episode>> ep = Episode::Create(row.model, eo);
        if (!ep.ok()) return ep.status();
        const BeliefFrame* f = &f0;
        bool correct = false;
        std::mt19937_64 views(eo.seed + 17);
        int taken = 0;
        for (int n = 0; n <= max_actions; ++n) {
          absl::StatusOr<StepResult> r = (*ep)->Observe(f->angle, f->belief);
          if (!r.ok()) return r.status();
          correct = r->predicted_label == t.label;
          acc[s][n] += correct;
          if (s == 0 && n == 3) {
            auto& cell = res.set_after3[taken];
            cell.first += 1, cell.second += correct;
          }
          if (!r->next_action) {
            for (int m = n + 1; m <= max_actions; ++m) acc[s][m] += correct;
            break;
          }
          if (s == 0 && n < max_actions) res.action_share[n][r->next_action->index] += 1;
          taken |= 1 << std::min<size_t>(r->next_action->index, 30);
          f = row.random_views ? &t.frames[views() % t.frames.size()]
                               : &t.Observe(r->next_action->target_angle);
        }
        ++starts;
      }
    }
    res.starts = starts;
    for (double& a : acc[s]) a /= std::max(1, starts);
    if (s == 0) {
      for (auto& share : res.action_share)
        for (double& x : share) x /= std::max(1, starts);
    }
  }
  res.mean.assign(max_actions + 1, 0.0);
  res.std.assign(max_actions + 1, 0.0);
  for (int n = 0; n <= max_actions; ++n) {
    for (int s = 0; s < res.seeds; ++s) res.mean[n] += acc[s][n] / res.seeds;
    for (int s = 0; s < res.seeds; ++s) {
      res.std[n] +=
          (acc[s][n] - res.mean[n]) * (acc[s][n] - res.mean[n]) / std::max(1, res.seeds - 1);
    }
    res.std[n] = std::sqrt(res.std[n]);
  }
  return res;
}

absl::StatusOr<EvalResult> EvaluateOnlineBts(const std::string& name, const ObjectModel& m,
                                             const std::vector<BeliefTrack>& train,
                                             const std::vector<BeliefTrack>& test, Arm arm,
                                             int max_actions, const BtsOptions& o) {
  EvalResult res;
  res.name = name;
  res.arm = static_cast<int>(arm);
  res.seeds = 1;
  res.mean.assign(max_actions + 1, 0.0);
  res.std.assign(max_actions + 1, 0.0);
  for (const BeliefTrack& t : test) {
    if (t.arm != arm) continue;
    for (size_t f0 = 0; f0 < t.frames.size(); ++f0) {
      SimState s;
      s.Start(&t, f0);
      res.mean[0] += s.Correct();
      int taken = 0;
      for (int n = 1; n <= max_actions; ++n) {
        const std::vector<double> q = OnlineBtsQ(m, train, s, o, max_actions - n + 1);
        int best = -1;
        for (size_t a = 0; a < q.size(); ++a)
          if (!std::isnan(q[a]) && (best < 0 || q[a] > q[best])) best = static_cast<int>(a);
        if (best >= 0) s.Observe(ActionFrame(m, s, best)), taken |= 1 << std::min(best, 30);
        res.mean[n] += s.Correct();
        if (n == 3) {
          auto& cell = res.set_after3[taken];
          cell.first += 1, cell.second += s.Correct();
        }
      }
      ++res.starts;
    }
  }
  if (res.starts == 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("online BTS: no test track on the ", ArmName(arm), " arm"));
  }
  for (double& v : res.mean) v /= res.starts;
  return res;
}

absl::StatusOr<std::vector<EvalResult>> AggregateOverRuns(
    const std::vector<std::vector<EvalResult>>& runs) {
  if (runs.empty()) return absl::InvalidArgumentError("no runs to aggregate");
  std::vector<EvalResult> out;
  const int n = static_cast<int>(runs.size());
  for (const EvalResult& r0 : runs[0]) {
    EvalResult agg = r0;
    agg.seeds = n;
    agg.over_training_seeds = true;
    agg.mean.assign(r0.mean.size(), 0.0);
    agg.std.assign(r0.mean.size(), 0.0);
    std::vector<const EvalResult*> same;
    for (int k = 0; k < n; ++k) {
      const EvalResult* hit = nullptr;
      for (const EvalResult& r : runs[k])
        if (r.name == r0.name && r.arm == r0.arm) hit = &r;
      if (hit == nullptr || hit->mean.size() != r0.mean.size()) {
        return absl::InvalidArgumentError(absl::StrCat("run ", k + 1, " has no row '", r0.name,
                                                       "' (", ArmName(static_cast<Arm>(r0.arm)),
                                                       " arm) with ", r0.mean.size(), " columns"));
      }
      same.push_back(hit);
    }
    bool identical = true;
    for (const EvalResult* r : same) identical = identical && r->mean == r0.mean;
    if (identical && n > 1 && !r0.learned) {
      out.push_back(r0);
      continue;
    }
    for (size_t c = 0; c < r0.mean.size(); ++c) {
      for (const EvalResult* r : same) agg.mean[c] += r->mean[c] / n;
      for (const EvalResult* r : same)
        agg.std[c] += (r->mean[c] - agg.mean[c]) * (r->mean[c] - agg.mean[c]) / std::max(1, n - 1);
      agg.std[c] = std::sqrt(agg.std[c]);
    }
    out.push_back(std::move(agg));
  }
  return out;
}

std::string ResultsMarkdown(const std::vector<EvalResult>& results) {
  std::string out;
  int arm = -1;
  for (const auto& r : results) {
    if (r.arm != arm) {
      arm = r.arm;
      absl::StrAppend(&out, "\n**", ArmName(static_cast<Arm>(arm)), " arm** (", r.starts,
                      " test starts)\n\n| policy | seeds |");
      for (size_t n = 0; n < r.mean.size(); ++n) absl::StrAppend(&out, " ", n, " |");
      absl::StrAppend(&out, "\n|---|---|");
      for (size_t n = 0; n < r.mean.size(); ++n) absl::StrAppend(&out, "---|");
      absl::StrAppend(&out, "\n");
    }
    absl::StrAppend(&out, "| ", r.name, " | ", r.seeds,
                    r.over_training_seeds ? " train" : (r.seeds > 1 ? " eval" : ""), " |");
    for (size_t n = 0; n < r.mean.size(); ++n) {
      absl::StrAppend(&out, absl::StrFormat(" %.3f +- %.3f |", r.mean[n], r.std[n]));
    }
    absl::StrAppend(&out, "\n");
  }
  return out;
}

std::string StepsToAccuracyMarkdown(const std::vector<EvalResult>& results,
                                    const std::vector<double>& levels) {
  std::string out;
  int arm = -1;
  for (const auto& r : results) {
    if (r.arm != arm) {
      arm = r.arm;
      absl::StrAppend(&out, "\n**", ArmName(static_cast<Arm>(arm)), " arm** (", r.starts,
                      " test starts; actions needed to reach the accuracy)\n\n| policy | peak "
                      "(at) |");
      for (double l : levels) absl::StrAppend(&out, absl::StrFormat(" %.2f |", l));
      absl::StrAppend(&out, "\n|---|---|");
      for (size_t i = 0; i < levels.size(); ++i) absl::StrAppend(&out, "---|");
      absl::StrAppend(&out, "\n");
    }
    size_t peak = 0;
    for (size_t n = 0; n < r.mean.size(); ++n)
      if (r.mean[n] > r.mean[peak]) peak = n;
    absl::StrAppend(&out, "| ", r.name, " | ",
                    absl::StrFormat("%.3f (%d)", r.mean.empty() ? 0.0 : r.mean[peak], peak), " |");
    for (double l : levels) {
      std::string cell = " - |";
      for (size_t n = 0; n < r.mean.size(); ++n) {
        if (r.mean[n] >= l) {
          cell = absl::StrCat(" ", n, " |");
          break;
        }
      }
      absl::StrAppend(&out, cell);
    }
    absl::StrAppend(&out, "\n");
  }
  return out;
}

std::string FixedSetsMarkdown(const ObjectModel& m, const std::vector<BeliefTrack>& tracks, int k,
                              const std::string& title) {
  const int A = static_cast<int>(m.actions.size());
  std::string out;
  for (int arm = 0; arm < kNumArms; ++arm) {
    std::vector<std::pair<double, int>> acc;  // {accuracy, set}
    for (int set = 0; set < (1 << A); ++set) {
      if (__builtin_popcount(set) != k) continue;
      double hit = 0, n = 0;
      for (const auto& t : tracks) {
        if (static_cast<int>(t.arm) != arm) continue;
        for (size_t f0 = 0; f0 < t.frames.size(); ++f0) {
          SimState s;
          s.Start(&t, f0);
          for (int a = 0; a < A; ++a) {
            if (!(set & (1 << a))) continue;
            if (std::abs(m.actions.values[a] - t.frames[f0].angle) <= m.angle_tolerance) continue;
            s.Observe(t.NearestFrame(m.actions.values[a]));
          }
          hit += s.Correct(), n += 1;
        }
      }
      acc.push_back({n > 0 ? hit / n : 0, set});
    }
    std::sort(acc.rbegin(), acc.rend());
    absl::StrAppend(&out, "\n**", ArmName(static_cast<Arm>(arm)), " arm**, ", title,
                    " (every start, the same ", k,
                    " positions)\n\n| positions | accuracy |\n|---|---|\n");
    for (const auto& [x, set] : acc) {
      std::string l = "{";
      for (int a = 0; a < A; ++a)
        if (set & (1 << a))
          absl::StrAppend(&l, l.size() > 1 ? ", " : "",
                          absl::StrFormat("%.2f", m.actions.values[a]));
      absl::StrAppend(&out, "| ", l, "} | ", absl::StrFormat("%.3f", x), " |\n");
    }
  }
  return out;
}

std::string SetsAfter3Markdown(const std::vector<EvalResult>& results, const ActionSet& actions,
                               int top) {
  auto label = [&](int set) {
    std::string s = "{";
    for (size_t a = 0; a < actions.size(); ++a)
      if (set & (1 << a))
        absl::StrAppend(&s, s.size() > 1 ? ", " : "", absl::StrFormat("%.2f", actions.values[a]));
    return absl::StrCat(s, "}");
  };
  std::string out;
  for (int arm = 0; arm < kNumArms; ++arm) {
    absl::StrAppend(&out, "\n**", ArmName(static_cast<Arm>(arm)),
                    " arm** (positions visited by actions 1-3: share of starts, accuracy after 3 "
                    "actions)\n\n| policy | sets |\n|---|---|\n");
    std::map<int, std::pair<int, int>> pooled;
    for (const auto& r : results) {
      if (r.arm != arm || r.set_after3.empty()) continue;
      int total = 0;
      for (const auto& [set, c] : r.set_after3) total += c.first;
      std::vector<std::pair<int, int>> sets;  // {episodes, set}
      for (const auto& [set, c] : r.set_after3) {
        sets.push_back({c.first, set});
        if (c.first >= 0.02 * total) pooled[set].first += c.first, pooled[set].second += c.second;
      }
      std::sort(sets.rbegin(), sets.rend());
      absl::StrAppend(&out, "| ", r.name, " |");
      for (int i = 0; i < std::min<int>(top, static_cast<int>(sets.size())); ++i) {
        const auto& c = r.set_after3.at(sets[i].second);
        absl::StrAppend(&out,
                        absl::StrFormat(" %s %.0f%% %.3f;", label(sets[i].second),
                                        100.0 * c.first / std::max(1, total),
                                        static_cast<double>(c.second) / std::max(1, c.first)));
      }
      absl::StrAppend(&out, " |\n");
    }
    int best = -1;
    double best_acc = -1;
    for (const auto& [set, c] : pooled) {
      const double acc = static_cast<double>(c.second) / std::max(1, c.first);
      if (c.first >= 50 && acc > best_acc) best = set, best_acc = acc;
    }
    if (best >= 0) {
      absl::StrAppend(
          &out, absl::StrFormat("| best set (pooled over the rows, >= 50 episodes) | %s %.3f |\n",
                                label(best), best_acc));
    }
  }
  return out;
}

std::string ActionShareMarkdown(const std::vector<EvalResult>& results, const ActionSet& actions,
                                int num_actions) {
  std::string out;
  int arm = -1;
  for (const auto& r : results) {
    if (r.action_share.size() < static_cast<size_t>(num_actions)) continue;
    if (r.arm != arm) {
      arm = r.arm;
      absl::StrAppend(&out, "\n**", ArmName(static_cast<Arm>(arm)), " arm**\n\n| policy |");
      for (int n = 1; n <= num_actions; ++n) {
        for (double v : actions.values) absl::StrAppend(&out, absl::StrFormat(" %d: %.2f |", n, v));
      }
      absl::StrAppend(&out, "\n|---|");
      for (int n = 0; n < num_actions * static_cast<int>(actions.size()); ++n)
        absl::StrAppend(&out, "---|");
      absl::StrAppend(&out, "\n");
    }
    absl::StrAppend(&out, "| ", r.name, " |");
    for (int n = 0; n < num_actions; ++n) {
      for (double x : r.action_share[n])
        absl::StrAppend(&out, absl::StrFormat(" %.0f%% |", 100 * x));
    }
    absl::StrAppend(&out, "\n");
  }
  return out;
}

absl::Status WriteResultsCsv(const std::vector<EvalResult>& results,
                             const std::filesystem::path& file) {
  std::ofstream out(file);
  out << "policy,arm,actions,mean,std,seeds,starts\n";
  for (const auto& r : results) {
    for (size_t n = 0; n < r.mean.size(); ++n) {
      // RFC 4180: row names such as "random DR (Dirichlet, revisits)" hold commas.
      out << (r.name.find_first_of(",\"") == std::string::npos
                  ? r.name
                  : absl::StrCat("\"", absl::StrReplaceAll(r.name, {{"\"", "\"\""}}), "\""))
          << "," << ArmName(static_cast<Arm>(r.arm)) << "," << n << ","
          << absl::StrFormat("%.4f,%.4f", r.mean[n], r.std[n]) << "," << r.seeds << "," << r.starts
          << "\n";
    }
  }
  if (!out) return absl::InternalError(absl::StrCat(file.string(), ": write failed"));
  return absl::OkStatus();
}

absl::Status WriteResultsPlot(const std::vector<EvalResult>& results, int arm,
                              const std::string& title, const std::filesystem::path& file) {
  const int W = 900, H = 560, L = 70, R = 230, T = 50, B = 60;
  cv::Mat img(H, W, CV_8UC3, cv::Scalar(255, 255, 255));
  std::vector<const EvalResult*> rows;
  double lo = 1, hi = 0;
  size_t N = 0;
  for (const auto& r : results) {
    if (r.arm != arm) continue;
    rows.push_back(&r);
    for (double v : r.mean) lo = std::min(lo, v), hi = std::max(hi, v);
    N = std::max(N, r.mean.size());
  }
  if (rows.empty() || N < 2) return absl::InvalidArgumentError("nothing to plot");
  lo = std::floor(lo * 20) / 20, hi = std::ceil(hi * 20) / 20;
  auto px = [&](double n) { return L + static_cast<int>(n * (W - L - R) / (N - 1)); };
  auto py = [&](double v) { return H - B - static_cast<int>((v - lo) / (hi - lo) * (H - T - B)); };
  cv::rectangle(img, cv::Point(L, T), cv::Point(W - R, H - B), cv::Scalar(0, 0, 0), 1);
  for (double v = lo; v <= hi + 1e-9; v += 0.05) {
    cv::line(img, cv::Point(L, py(v)), cv::Point(W - R, py(v)), cv::Scalar(225, 225, 225), 1);
    cv::putText(img, absl::StrFormat("%.2f", v), cv::Point(L - 50, py(v) + 5),
                cv::FONT_HERSHEY_SIMPLEX, 0.45, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  }
  for (size_t n = 0; n < N; ++n) {
    cv::putText(img, absl::StrCat(n), cv::Point(px(n) - 4, H - B + 20), cv::FONT_HERSHEY_SIMPLEX,
                0.5, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  }
  cv::putText(img, "actions taken", cv::Point((W - R) / 2 - 30, H - 15), cv::FONT_HERSHEY_SIMPLEX,
              0.55, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  cv::putText(img, title, cv::Point(L, 30), cv::FONT_HERSHEY_SIMPLEX, 0.6, cv::Scalar(0, 0, 0), 1,
              cv::LINE_AA);
  const cv::Scalar colours[] = {{60, 60, 60},  {200, 120, 0},   {0, 160, 0},   {0, 0, 220},
                                {160, 0, 160}, {0, 140, 220},   {120, 60, 0},  {220, 0, 120},
                                {0, 200, 200}, {100, 100, 255}, {150, 150, 0}, {0, 90, 60}};
  for (size_t i = 0; i < rows.size(); ++i) {
    const cv::Scalar c = colours[i % 12];
    for (size_t n = 0; n + 1 < rows[i]->mean.size(); ++n) {
      cv::line(img, cv::Point(px(n), py(rows[i]->mean[n])),
               cv::Point(px(n + 1), py(rows[i]->mean[n + 1])), c, 2, cv::LINE_AA);
    }
    for (size_t n = 0; n < rows[i]->mean.size(); ++n) {
      cv::circle(img, cv::Point(px(n), py(rows[i]->mean[n])), 3, c, -1, cv::LINE_AA);
    }
    const int ly = T + 20 + static_cast<int>(i) * 22;
    cv::line(img, cv::Point(W - R + 15, ly - 4), cv::Point(W - R + 40, ly - 4), c, 2);
    cv::putText(img, rows[i]->name, cv::Point(W - R + 45, ly), cv::FONT_HERSHEY_SIMPLEX, 0.42, c, 1,
                cv::LINE_AA);
  }
  if (!cv::imwrite(file.string(), img)) {
    return absl::InternalError(absl::StrCat(file.string(), ": cannot write PNG"));
  }
  return absl::OkStatus();
}

}  // namespace rubi::aor::learn
