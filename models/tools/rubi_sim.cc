// rubi-sim: writes a SIMULATED object model directory and a belief-track file
// (the test tracks) for the demo, the benchmarks and the end-to-end tests.
// Nothing it produces describes real objects; the model card says so.
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <string>

#include "CLI/CLI.hpp"
#include "models/aor/object_model.h"
#include "models/aor/sim.h"
#include "models/aor/tracks.h"
#include "spdlog/spdlog.h"

int main(int argc, char** argv) {
  rubi::aor::SimOptions opt;
  std::string out_model, out_tracks, out_train_tracks;
  bool no_dirichlet = false;
  CLI::App app{
      "Generate a simulated active-recognition world: an object model directory and "
      "belief tracks (see models/aor/sim.h and docs/belief-tracks.md)"};
  app.add_option("--out-model", out_model, "Model directory to write (replaced if present)")
      ->required();
  app.add_option("--out-tracks", out_tracks, "CSV file for the test tracks")->required();
  app.add_option("--out-train-tracks", out_train_tracks, "Optional CSV file for the train tracks");
  app.add_option("--objects", opt.num_objects, "Number of objects (labels)")
      ->check(CLI::Range(4, 1000))
      ->capture_default_str();
  app.add_option("--seed", opt.seed, "Generator seed")->capture_default_str();
  app.add_option("--train-tracks-per-arm", opt.train_tracks_per_arm,
                 "Train tracks per object and arm")
      ->check(CLI::Range(1, 100))
      ->capture_default_str();
  app.add_option("--test-tracks-per-arm", opt.test_tracks_per_arm, "Test tracks per object and arm")
      ->check(CLI::Range(1, 100))
      ->capture_default_str();
  app.add_option("--concentration", opt.concentration,
                 "Per-view Dirichlet concentration at 20 objects (higher = cleaner views)")
      ->check(CLI::Range(0.5, 1000.0))
      ->capture_default_str();
  app.add_option("--name", opt.model_name, "Model name written to the manifest")
      ->capture_default_str();
  app.add_flag("--no-dirichlet", no_dirichlet, "Skip fitting Dirichlet parameters (faster)");
  CLI11_PARSE(app, argc, argv);
  opt.fit_dirichlet = !no_dirichlet;

  const auto t0 = std::chrono::steady_clock::now();
  spdlog::info("generating {} objects, seed {}, {} train / {} test tracks per object and arm",
               opt.num_objects, opt.seed, opt.train_tracks_per_arm, opt.test_tracks_per_arm);
  auto world = rubi::aor::GenerateSimWorld(opt);
  if (!world.ok()) {
    spdlog::error("{}", world.status().ToString());
    return 2;
  }
  spdlog::info("{} train tracks, {} test tracks; single-view accuracy train {:.3f}, test {:.3f}",
               world->train.size(), world->test.size(), rubi::aor::SingleViewAccuracy(world->train),
               rubi::aor::SingleViewAccuracy(world->test));
  auto model = rubi::aor::BuildSimModel(*world, opt,
                                        [](std::string_view line) { spdlog::info("{}", line); });
  if (!model.ok()) {
    spdlog::error("building the model failed: {}", model.status().ToString());
    return 1;
  }
  if (absl::Status s =
          rubi::aor::SaveObjectModel(*model, out_model, rubi::aor::SimModelCard(*world, opt));
      !s.ok()) {
    spdlog::error("saving the model to {} failed: {}", out_model, s.ToString());
    return 1;
  }
  spdlog::info("wrote model '{}' to {}", model->name, out_model);
  if (absl::Status s = rubi::aor::WriteBeliefTracks(out_tracks, world->labels, world->test);
      !s.ok()) {
    spdlog::error("{}", s.ToString());
    return 1;
  }
  spdlog::info("wrote {} test tracks to {}", world->test.size(), out_tracks);
  if (!out_train_tracks.empty()) {
    if (absl::Status s =
            rubi::aor::WriteBeliefTracks(out_train_tracks, world->labels, world->train);
        !s.ok()) {
      spdlog::error("{}", s.ToString());
      return 1;
    }
    spdlog::info("wrote {} train tracks to {}", world->train.size(), out_train_tracks);
  }
  spdlog::info("done in {:.1f} s",
               std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  return 0;
}
