#include "models/aor/tracks.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "absl/strings/string_view.h"
#include "absl/strings/strip.h"

namespace rubi::aor {

size_t BeliefTrack::NearestFrame(double angle) const {
  // Frames are sorted, so the nearest one is next to the lower bound.
  auto it = std::lower_bound(frames.begin(), frames.end(), angle,
                             [](const BeliefFrame& f, double a) { return f.angle < a; });
  if (it == frames.begin()) return 0;
  if (it == frames.end()) return frames.size() - 1;
  const size_t hi = static_cast<size_t>(it - frames.begin());
  const size_t lo = hi - 1;
  return (angle - frames[lo].angle) <= (frames[hi].angle - angle) ? lo : hi;
}

namespace {

absl::Status LineError(const std::filesystem::path& path, int line, absl::string_view what) {
  return absl::InvalidArgumentError(absl::StrCat(path.string(), ":", line, ": ", what));
}

bool ParseArm(absl::string_view s, Arm* arm) {
  if (s == "left") {
    *arm = Arm::kLeft;
  } else if (s == "right") {
    *arm = Arm::kRight;
  } else {
    return false;
  }
  return true;
}

}  // namespace

absl::StatusOr<std::vector<BeliefTrack>> ReadBeliefTracks(const std::filesystem::path& path,
                                                          const std::vector<std::string>& labels) {
  std::ifstream in(path);
  if (!in) return absl::NotFoundError(absl::StrCat(path.string(), ": cannot open track file"));
  std::map<std::string, int, std::less<>> label_index;
  for (size_t i = 0; i < labels.size(); ++i) label_index.emplace(labels[i], static_cast<int>(i));
  const size_t num_labels = labels.size();

  std::vector<BeliefTrack> tracks;
  std::map<std::string, size_t, std::less<>> seen;  // id -> index in tracks
  std::string raw;
  int line_no = 0;
  bool have_header = false;
  while (std::getline(in, raw)) {
    ++line_no;
    absl::string_view line = absl::StripSuffix(raw, "\r");
    if (line.empty() || line.front() == '#') continue;
    std::vector<absl::string_view> cols = absl::StrSplit(line, ',');
    if (!have_header) {
      if (cols.size() < 5 || cols[0] != "track" || cols[1] != "label" || cols[2] != "arm" ||
          cols[3] != "angle") {
        return LineError(path, line_no, "header must start with track,label,arm,angle,p0");
      }
      if (cols.size() - 4 != num_labels) {
        return LineError(path, line_no,
                         absl::StrCat("header has ", cols.size() - 4,
                                      " belief columns but the model has ", num_labels, " labels"));
      }
      for (size_t i = 4; i < cols.size(); ++i) {
        if (cols[i] != absl::StrCat("p", i - 4)) {
          return LineError(
              path, line_no,
              absl::StrCat("belief column ", i + 1, " is '", cols[i], "', expected p", i - 4));
        }
      }
      have_header = true;
      continue;
    }
    if (cols.size() != num_labels + 4) {
      return LineError(path, line_no,
                       absl::StrCat("has ", cols.size(), " columns, header has ", num_labels + 4));
    }
    if (cols[0].empty()) return LineError(path, line_no, "empty track id");
    auto label_it = label_index.find(cols[1]);
    if (label_it == label_index.end()) {
      return LineError(path, line_no, absl::StrCat("unknown label '", cols[1], "'"));
    }
    Arm arm;
    if (!ParseArm(cols[2], &arm)) {
      return LineError(path, line_no,
                       absl::StrCat("arm is '", cols[2], "', expected left or right"));
    }
    BeliefFrame frame;
    if (!absl::SimpleAtod(cols[3], &frame.angle) || !std::isfinite(frame.angle)) {
      return LineError(path, line_no, absl::StrCat("angle '", cols[3], "' is not a finite number"));
    }
    frame.belief.resize(num_labels);
    for (size_t i = 0; i < num_labels; ++i) {
      float v;
      if (!absl::SimpleAtof(cols[4 + i], &v) || !std::isfinite(v) || v < 0.0f) {
        return LineError(
            path, line_no,
            absl::StrCat("p", i, " = '", cols[4 + i], "' is not a finite non-negative number"));
      }
      frame.belief[i] = v;
    }

    auto seen_it = seen.find(cols[0]);
    if (seen_it == seen.end()) {
      seen.emplace(std::string(cols[0]), tracks.size());
      BeliefTrack& t = tracks.emplace_back();
      t.id = std::string(cols[0]);
      t.label = label_it->second;
      t.arm = arm;
    } else if (seen_it->second != tracks.size() - 1) {
      return LineError(path, line_no,
                       absl::StrCat("rows of track '", cols[0], "' are not contiguous"));
    }
    BeliefTrack& t = tracks.back();
    if (t.label != label_it->second || t.arm != arm) {
      return LineError(path, line_no,
                       absl::StrCat("track '", t.id, "' changes label or arm mid-track"));
    }
    t.frames.push_back(std::move(frame));
  }
  if (in.bad()) return absl::DataLossError(absl::StrCat(path.string(), ": read error"));
  if (!have_header) return LineError(path, line_no, "no header line (empty file?)");
  for (BeliefTrack& t : tracks) {
    std::stable_sort(t.frames.begin(), t.frames.end(),
                     [](const BeliefFrame& a, const BeliefFrame& b) { return a.angle < b.angle; });
  }
  return tracks;
}

absl::Status WriteBeliefTracks(const std::filesystem::path& path,
                               const std::vector<std::string>& labels,
                               const std::vector<BeliefTrack>& tracks) {
  std::ofstream out(path, std::ios::trunc);
  if (!out) return absl::PermissionDeniedError(absl::StrCat(path.string(), ": cannot write"));
  std::string buf = "track,label,arm,angle";
  for (size_t i = 0; i < labels.size(); ++i) absl::StrAppend(&buf, ",p", i);
  buf += '\n';
  out << buf;
  for (const BeliefTrack& t : tracks) {
    if (t.id.empty() || t.id.find_first_of(",\n\r") != std::string::npos) {
      return absl::InvalidArgumentError(
          absl::StrCat("track id '", t.id, "' is empty or contains a comma or newline"));
    }
    if (t.label < 0 || static_cast<size_t>(t.label) >= labels.size()) {
      return absl::InvalidArgumentError(absl::StrCat("track '", t.id, "' has label index ", t.label,
                                                     ", model has ", labels.size()));
    }
    for (const BeliefFrame& f : t.frames) {
      if (f.belief.size() != labels.size()) {
        return absl::InvalidArgumentError(absl::StrCat("track '", t.id, "' has a belief of length ",
                                                       f.belief.size(), ", expected ",
                                                       labels.size()));
      }
      buf.clear();
      // %.9g / %.17g round-trip float / double exactly.
      absl::StrAppend(&buf, t.id, ",", labels[t.label], ",", ArmName(t.arm), ",",
                      absl::StrFormat("%.17g", f.angle));
      for (float p : f.belief) absl::StrAppend(&buf, ",", absl::StrFormat("%.9g", p));
      buf += '\n';
      out << buf;
    }
  }
  out.flush();
  if (!out) return absl::DataLossError(absl::StrCat(path.string(), ": write failed"));
  return absl::OkStatus();
}

}  // namespace rubi::aor
