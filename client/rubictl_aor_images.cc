#include "client/rubictl_aor_images.h"

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "models/aor_learn/dataset.h"

namespace rubi::client {
namespace {

namespace fs = std::filesystem;
namespace learn = aor::learn;

int Fail(const absl::Status& s) {
  std::fprintf(stderr, "rubictl run-images: %s\n", std::string(s.message()).c_str());
  return 1;
}

// Image bytes by path, read once: every policy replays the same frames.
class ImageCache {
 public:
  absl::StatusOr<const std::string*> Get(const fs::path& path) {
    auto it = bytes_.find(path.string());
    if (it != bytes_.end()) return &it->second;
    std::ifstream in(path, std::ios::binary);
    if (!in) return absl::NotFoundError(absl::StrCat(path.string(), ": cannot open image"));
    std::string b((std::istreambuf_iterator<char>(in)), {});
    return &bytes_.emplace(path.string(), std::move(b)).first->second;
  }

 private:
  absl::flat_hash_map<std::string, std::string> bytes_;
};

// Predicted label name after each of `k` observations (the last one repeated
// when the daemon ends the episode early).
absl::StatusOr<std::vector<std::string>> RunImageEpisode(
    RubiClient& client, const learn::TrackDataset& ds, const learn::ImageTrack& t, size_t frame,
    const std::string& model, const std::string& policy, int k, uint64_t seed, ImageCache* cache) {
  v1::StartEpisodeRequest start;
  start.set_model(model);
  start.set_arm(t.arm == aor::Arm::kLeft ? v1::ARM_LEFT : v1::ARM_RIGHT);
  start.set_policy(policy);
  start.set_max_steps(static_cast<uint32_t>(k));
  start.set_seed(seed);
  start.set_initial_wrist_angle(t.frames[frame].angle);
  auto started = client.StartEpisode(start);
  if (!started.ok()) return started.status();
  std::vector<std::string> predicted;
  for (int step = 1; step <= k; ++step) {
    const learn::ImageFrame& f = t.frames[frame];
    auto bytes = cache->Get(ds.ImagePath(f));
    if (!bytes.ok()) return bytes.status();
    v1::ObserveRequest req;
    req.set_episode_id(started->episode_id());
    req.set_wrist_angle(f.angle);
    req.set_step(static_cast<uint32_t>(step));
    req.set_top_k(1);
    req.mutable_image()->mutable_image()->set_encoded(**bytes);
    if (f.bbox) {
      v1::Box* b = req.mutable_image()->mutable_bbox();
      b->set_x(static_cast<float>(f.bbox->x));
      b->set_y(static_cast<float>(f.bbox->y));
      b->set_width(static_cast<float>(f.bbox->width));
      b->set_height(static_cast<float>(f.bbox->height));
    }
    auto r = client.Observe(req);
    if (!r.ok()) {
      return absl::Status(r.status().code(), absl::StrCat(f.image, ": ", r.status().message()));
    }
    predicted.push_back(r->predicted_label());
    if (r->done() || !r->has_next_action()) break;
    frame = t.NearestFrame(r->next_action().target_angle());
  }
  while (static_cast<int>(predicted.size()) < k) predicted.push_back(predicted.back());
  (void)client.EndEpisode(started->episode_id());
  return predicted;
}

}  // namespace

CLI::App* AddRunImagesCommand(CLI::App& app, RunImagesArgs* a) {
  CLI::App* c = app.add_subcommand(
      "run-images",
      "Accuracy after 0..K-1 actions per policy, sending the test tracks' IMAGES to the daemon");
  c->add_option("--model", a->model, "Object model name (must accept images)")->required();
  c->add_option("--tracks", a->tracks, "Track dataset directory (or its tracks.json)")->required();
  c->add_option("--policy", a->policies, "Comma-separated policies")->capture_default_str();
  c->add_option("--episodes", a->episodes, "Episodes per policy")
      ->check(CLI::Range(1, 10000000))
      ->capture_default_str();
  c->add_option("--max-steps", a->max_steps, "Observations per episode (K)")
      ->check(CLI::Range(1, 1000))
      ->capture_default_str();
  c->add_option("--seed", a->seed, "Seed of the starts and policies")->capture_default_str();
  c->add_option("--csv", a->csv, "Also write the table as CSV");
  return c;
}

int CmdRunImages(RubiClient& client, const RunImagesArgs& a) {
  auto info = client.GetModelInfo(a.model);
  if (!info.ok()) return Fail(info.status());
  if (info->models_size() != 1 || !info->models(0).accepts_images()) {
    return Fail(absl::FailedPreconditionError(
        absl::StrCat("model ", a.model,
                     " does not accept images (no observation_classifier.json); use `run` "
                     "with belief tracks")));
  }
  fs::path dir = a.tracks;
  if (dir.filename() == "tracks.json") dir = dir.parent_path();
  auto ds = learn::ReadTrackDataset(dir, /*check_images=*/false);
  if (!ds.ok()) return Fail(ds.status());
  std::vector<const learn::ImageTrack*> test;
  for (const auto& t : ds->tracks) {
    if (t.split == learn::Split::kTest) test.push_back(&t);
  }
  if (test.empty()) {
    return Fail(absl::InvalidArgumentError(absl::StrCat(dir.string(), " has no test tracks")));
  }
  std::vector<std::string> policies = absl::StrSplit(a.policies, ',', absl::SkipEmpty());
  if (policies.empty()) return Fail(absl::InvalidArgumentError("--policy lists no policy"));

  struct Start {
    size_t track, frame;
  };
  std::vector<Start> starts(a.episodes);
  std::mt19937_64 rng(a.seed);
  for (Start& s : starts) {
    s.track = std::uniform_int_distribution<size_t>(0, test.size() - 1)(rng);
    s.frame = std::uniform_int_distribution<size_t>(0, test[s.track]->frames.size() - 1)(rng);
  }
  const int k = a.max_steps;
  ImageCache cache;
  std::vector<std::vector<double>> accuracy(policies.size(), std::vector<double>(k, 0.0));
  std::vector<double> mean_ms(policies.size(), 0.0);
  for (size_t p = 0; p < policies.size(); ++p) {
    std::vector<int> correct(k, 0);
    auto t0 = std::chrono::steady_clock::now();
    for (int e = 0; e < a.episodes; ++e) {
      const learn::ImageTrack& t = *test[starts[e].track];
      auto pred = RunImageEpisode(client, *ds, t, starts[e].frame, a.model, policies[p], k,
                                  a.seed * 1000003 + e, &cache);
      if (!pred.ok()) {
        return Fail(absl::Status(
            pred.status().code(),
            absl::StrCat("policy ", policies[p], ", episode ", e, ": ", pred.status().message())));
      }
      for (int s = 0; s < k; ++s) correct[s] += (*pred)[s] == ds->labels[t.label];
    }
    const double secs =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    for (int s = 0; s < k; ++s) accuracy[p][s] = static_cast<double>(correct[s]) / a.episodes;
    mean_ms[p] = secs / a.episodes * 1e3;
  }

  std::printf(
      "accuracy after N actions from IMAGES: model %s, %d episodes per policy over %zu test "
      "tracks of %s\n",
      a.model.c_str(), a.episodes, test.size(), dir.string().c_str());
  std::string header = absl::StrFormat("%-12s", "policy");
  for (int s = 0; s < k; ++s) absl::StrAppend(&header, absl::StrFormat(" %6d", s));
  absl::StrAppend(&header, "   ms/episode");
  std::printf("%s\n", header.c_str());
  for (size_t p = 0; p < policies.size(); ++p) {
    std::string row = absl::StrFormat("%-12s", policies[p]);
    for (int s = 0; s < k; ++s) absl::StrAppend(&row, absl::StrFormat(" %6.3f", accuracy[p][s]));
    absl::StrAppend(&row, absl::StrFormat("   %10.2f", mean_ms[p]));
    std::printf("%s\n", row.c_str());
  }
  if (!a.csv.empty()) {
    std::ofstream csv(a.csv);
    csv << "policy,actions,accuracy,episodes,mean_episode_ms\n";
    for (size_t p = 0; p < policies.size(); ++p) {
      for (int s = 0; s < k; ++s) {
        csv << absl::StrFormat("%s,%d,%.6f,%d,%.4f\n", policies[p], s, accuracy[p][s], a.episodes,
                               mean_ms[p]);
      }
    }
    if (!csv) return Fail(absl::PermissionDeniedError(absl::StrCat(a.csv, ": write failed")));
  }
  return 0;
}

}  // namespace rubi::client
