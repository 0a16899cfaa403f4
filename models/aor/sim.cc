#include "models/aor/sim.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "models/aor/belief.h"

namespace rubi::aor {
namespace {

constexpr double kPi = std::numbers::pi;

// Derives independent streams from one seed, so that changing e.g. the number
// of test tracks does not change the objects' profiles.
uint64_t Mix(uint64_t seed, uint64_t a, uint64_t b = 0) {
  uint64_t z = seed ^ (a * 0x9E3779B97F4A7C15ull) ^ (b * 0xC2B2AE3D27D4EB4Full);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

// Distinctiveness profile of one object on one arm, tabulated on a fine grid.
struct Profile {
  static constexpr int kGrid = 257;
  std::vector<double> u;  // in [0, 1], the squared normalised cosine mix

  double At(double angle) const {
    const double x = std::clamp(angle / kPi, 0.0, 1.0) * (kGrid - 1);
    const int i = std::min(static_cast<int>(x), kGrid - 2);
    const double f = x - i;
    return u[i] * (1 - f) + u[i + 1] * f;
  }
};

Profile MakeProfile(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> freq(0.4, 2.6), phase(0, 2 * kPi), amp(0.3, 1.0);
  double w[3], p[3], a[3];
  for (int k = 0; k < 3; ++k) w[k] = freq(rng), p[k] = phase(rng), a[k] = amp(rng);
  Profile prof;
  prof.u.resize(Profile::kGrid);
  for (int i = 0; i < Profile::kGrid; ++i) {
    const double theta = kPi * i / (Profile::kGrid - 1);
    double v = 0;
    for (int k = 0; k < 3; ++k) v += a[k] * std::cos(w[k] * theta + p[k]);
    prof.u[i] = v;
  }
  const auto [lo, hi] = std::minmax_element(prof.u.begin(), prof.u.end());
  const double mn = *lo, range = std::max(*hi - *lo, 1e-9);
  for (double& v : prof.u) {
    const double n = (v - mn) / range;
    v = n * n;
  }
  return prof;
}

// Gripper occlusion, identical for every grasp: the gripper hides most of
// the object near both ends of the wrist range.
double Occlusion(double angle) { return 0.35 + 0.65 * std::sin(std::clamp(angle, 0.0, kPi)); }

struct ObjectSpec {
  std::vector<int> siblings;
  double sibling_weight = 0.5;
  Profile profile[kNumArms];
};

struct Nuisance {
  double shift, quality, concentration;
};

void SampleDirichlet(std::mt19937_64& rng, const std::vector<double>& alpha,
                     std::vector<double>* out) {
  double sum = 0;
  for (size_t i = 0; i < alpha.size(); ++i) {
    std::gamma_distribution<double> g(alpha[i], 1.0);
    (*out)[i] = g(rng);
    sum += (*out)[i];
  }
  if (sum <= 0) {  // all draws underflowed: fall back to the mean
    double s = 0;
    for (double a : alpha) s += a;
    for (size_t i = 0; i < alpha.size(); ++i) (*out)[i] = alpha[i] / s;
    return;
  }
  for (double& v : *out) v /= sum;
}

BeliefTrack MakeTrack(const SimOptions& opt, const std::vector<ObjectSpec>& objects, int object,
                      Arm arm, const Nuisance& nz, std::string id, std::mt19937_64& rng) {
  const int c = opt.num_objects;
  const ObjectSpec& spec = objects[object];
  BeliefTrack track;
  track.id = std::move(id);
  track.label = object;
  track.arm = arm;
  std::uniform_real_distribution<double> jitter(-0.15, 0.15);
  const double step = kPi / opt.frame_steps;
  std::vector<double> mean(c), alpha(c), sample(c), prev;
  for (int j = 0; j <= opt.frame_steps; ++j) {
    const double angle = std::clamp(j * step + jitter(rng) * step, 0.0, kPi);
    const double u = spec.profile[static_cast<int>(arm)].At(angle + nz.shift);
    const double d = std::clamp((0.05 + 0.85 * u) * nz.quality * Occlusion(angle), 0.05, 0.9);
    const double rest = 1.0 - d;
    const double sib_each = rest * spec.sibling_weight / spec.siblings.size();
    const double uni_each = rest * (1.0 - spec.sibling_weight) / c;
    for (int k = 0; k < c; ++k) mean[k] = uni_each;
    mean[object] += d;
    for (int s : spec.siblings) mean[s] += sib_each;
    const double kappa = opt.concentration * c * nz.concentration / 20.0;
    for (int k = 0; k < c; ++k) alpha[k] = std::max(kappa * mean[k], 1e-3);
    SampleDirichlet(rng, alpha, &sample);
    // Adjacent views share most of their appearance.
    if (!prev.empty()) {
      for (int k = 0; k < c; ++k) sample[k] = 0.5 * prev[k] + 0.5 * sample[k];
    }
    prev = sample;
    BeliefFrame& f = track.frames.emplace_back();
    f.angle = angle;
    f.belief.assign(sample.begin(), sample.end());
  }
  std::sort(track.frames.begin(), track.frames.end(),
            [](const BeliefFrame& a, const BeliefFrame& b) { return a.angle < b.angle; });
  return track;
}

int Argmax(const std::vector<float>& v) {
  return static_cast<int>(std::max_element(v.begin(), v.end()) - v.begin());
}

}  // namespace

std::vector<std::string> ToyNames(int n) {
  static const char* const kNames[] = {
      "teddy_bear", "giraffe",     "elephant", "duck",    "penguin", "lion",  "monkey", "frog",
      "owl",        "turtle",      "dolphin",  "zebra",   "hippo",   "koala", "panda",  "bunny",
      "puppy",      "kitten",      "dinosaur", "octopus", "ladybug", "bee",   "fox",    "hedgehog",
      "pig",        "cow",         "sheep",    "horse",   "tiger",   "whale", "crab",   "snail",
      "dragon",     "caterpillar", "unicorn",  "robot",   "rocket",  "train", "ball",   "star"};
  constexpr int kCount = sizeof(kNames) / sizeof(kNames[0]);
  std::vector<std::string> out;
  out.reserve(n);
  for (int i = 0; i < n; ++i) {
    out.push_back(i < kCount ? std::string(kNames[i])
                             : absl::StrCat(kNames[i % kCount], "_", i / kCount + 1));
  }
  return out;
}

absl::StatusOr<SimWorld> GenerateSimWorld(const SimOptions& opt) {
  if (opt.num_objects < 4 || opt.num_objects > 1000) {
    return absl::InvalidArgumentError(
        absl::StrCat("objects = ", opt.num_objects, " is out of range [4, 1000]"));
  }
  if (opt.train_tracks_per_arm < 1 || opt.test_tracks_per_arm < 1) {
    return absl::InvalidArgumentError("train/test tracks per arm must be >= 1");
  }
  if (opt.frame_steps < 4 || opt.frame_steps > 1024) {
    return absl::InvalidArgumentError(
        absl::StrCat("frame_steps = ", opt.frame_steps, " is out of range [4, 1024]"));
  }
  const int c = opt.num_objects;
  SimWorld world;
  world.labels = ToyNames(c);

  std::vector<ObjectSpec> objects(c);
  for (int o = 0; o < c; ++o) {
    std::mt19937_64 rng(Mix(opt.seed, 1, o));
    std::uniform_int_distribution<int> nsib(1, 3), other(0, c - 2);
    const int n = nsib(rng);
    while (static_cast<int>(objects[o].siblings.size()) < n) {
      int s = other(rng);
      if (s >= o) ++s;  // never the object itself
      if (std::find(objects[o].siblings.begin(), objects[o].siblings.end(), s) ==
          objects[o].siblings.end()) {
        objects[o].siblings.push_back(s);
      }
    }
    objects[o].sibling_weight = std::uniform_real_distribution<double>(0.15, 0.35)(rng);
    for (int a = 0; a < kNumArms; ++a) objects[o].profile[a] = MakeProfile(rng);
  }

  for (int split = 0; split < 2; ++split) {
    const bool test = split == 1;
    const int per_arm = test ? opt.test_tracks_per_arm : opt.train_tracks_per_arm;
    std::vector<BeliefTrack>& out = test ? world.test : world.train;
    for (int o = 0; o < c; ++o) {
      for (int a = 0; a < kNumArms; ++a) {
        for (int k = 0; k < per_arm; ++k) {
          std::mt19937_64 rng(
              Mix(opt.seed, 2 + split,
                  (static_cast<uint64_t>(o) << 20) | (static_cast<uint64_t>(a) << 16) | k));
          const double max_shift = test ? 0.4 : 0.2;
          Nuisance nz;
          nz.shift = std::uniform_real_distribution<double>(-max_shift, max_shift)(rng);
          nz.quality = std::uniform_real_distribution<double>(test ? 0.6 : 0.8, 1.1)(rng);
          nz.concentration = std::uniform_real_distribution<double>(0.7, 1.3)(rng);
          const Arm arm = static_cast<Arm>(a);
          out.push_back(MakeTrack(
              opt, objects, o, arm, nz,
              absl::StrCat(test ? "test-" : "train-", world.labels[o], "-", ArmName(arm), "-", k),
              rng));
        }
      }
    }
  }
  return world;
}

double SingleViewAccuracy(const std::vector<BeliefTrack>& tracks) {
  size_t n = 0, correct = 0;
  for (const BeliefTrack& t : tracks) {
    for (const BeliefFrame& f : t.frames) {
      ++n;
      correct += Argmax(f.belief) == t.label;
    }
  }
  return n == 0 ? 0.0 : static_cast<double>(correct) / n;
}

absl::StatusOr<ObjectModel> BuildSimModel(const SimWorld& world, const SimOptions& opt,
                                          const ProgressFn& progress) {
  const int c = static_cast<int>(world.labels.size());
  ObjectModel m;
  m.name = opt.model_name;
  m.description = absl::StrFormat(
      "Simulated toy world: %d objects, per-view beliefs from a seeded generator (seed %d)", c,
      opt.seed);
  m.provenance = absl::StrFormat("simulated (rubi-sim, seed %d)", opt.seed);
  m.labels = world.labels;
  m.actions.kind = ActionKind::kRelative;
  for (int k : {4, 8, 16, 32, 64}) m.actions.values.push_back(-kPi / k);
  for (int k : {64, 32, 16, 8, 4}) m.actions.values.push_back(kPi / k);
  for (AngleRange& r : m.arm_range) r = AngleRange{0.0, kPi};
  // Half the frame spacing: a target that maps to an already seen frame under
  // nearest-frame simulation counts as visited.
  m.angle_tolerance = 0.5 * kPi / opt.frame_steps;
  m.default_policy = "infogain";

  // Observation model: counts of argmax per (bin, true) on train frames.
  const int bins = opt.observation_bins;
  for (int a = 0; a < kNumArms; ++a) {
    ObservationModel om;
    om.num_bins = bins;
    om.num_labels = c;
    std::vector<double> counts(static_cast<size_t>(bins) * c * c, 1.0);  // Laplace
    for (const BeliefTrack& t : world.train) {
      if (static_cast<int>(t.arm) != a) continue;
      for (const BeliefFrame& f : t.frames) {
        const int bin = om.BinOf(f.angle, m.arm_range[a]);
        counts[(static_cast<size_t>(bin) * c + t.label) * c + Argmax(f.belief)] += 1.0;
      }
    }
    om.probs.resize(counts.size());
    for (size_t row = 0; row < static_cast<size_t>(bins) * c; ++row) {
      double sum = 0;
      for (int p = 0; p < c; ++p) sum += counts[row * c + p];
      for (int p = 0; p < c; ++p)
        om.probs[row * c + p] = static_cast<float>(counts[row * c + p] / sum);
    }
    m.observation[a] = std::move(om);
  }

  if (opt.fit_dirichlet) {
    DirichletParams dp;
    dp.num_slots = static_cast<int>(m.actions.size()) + 1;
    dp.num_labels = c;
    dp.alpha.resize(static_cast<size_t>(dp.num_slots) * c * c);
    std::vector<std::vector<const BeliefTrack*>> by_object(c);
    for (const BeliefTrack& t : world.train) by_object[t.label].push_back(&t);
    std::mt19937_64 rng(Mix(opt.seed, 7));
    for (int slot = 0; slot < dp.num_slots; ++slot) {
      for (int o = 0; o < c; ++o) {
        // Beliefs the slot produces: slot 0 is any first view; slot a + 1 is
        // the view GERMS simulation reaches by action a from a random frame.
        std::vector<std::vector<float>> beliefs;
        beliefs.reserve(opt.dirichlet_samples);
        std::uniform_int_distribution<size_t> pick_track(0, by_object[o].size() - 1);
        for (int s = 0; s < opt.dirichlet_samples; ++s) {
          const BeliefTrack& t = *by_object[o][pick_track(rng)];
          const size_t i = std::uniform_int_distribution<size_t>(0, t.frames.size() - 1)(rng);
          if (slot == 0) {
            beliefs.push_back(t.frames[i].belief);
          } else {
            const double target = m.actions.TargetAngle(slot - 1, t.frames[i].angle,
                                                        m.arm_range[static_cast<int>(t.arm)]);
            beliefs.push_back(t.Observe(target).belief);
          }
        }
        std::vector<double> alpha =
            FitDirichlet(beliefs, std::vector<double>(c, 1.0), opt.dirichlet_iterations);
        std::copy(alpha.begin(), alpha.end(),
                  dp.alpha.begin() + (static_cast<size_t>(slot) * c + o) * c);
      }
      if (progress) {
        progress(absl::StrFormat("fitted Dirichlet slot %d/%d", slot + 1, dp.num_slots));
      }
    }
    dp.ComputeNormalisers();
    m.dirichlet = std::move(dp);
  }
  if (absl::Status s = m.Validate(); !s.ok()) return s;
  return m;
}

std::string SimModelCard(const SimWorld& world, const SimOptions& opt) {
  size_t train_frames = 0, test_frames = 0;
  for (const BeliefTrack& t : world.train) train_frames += t.frames.size();
  for (const BeliefTrack& t : world.test) test_frames += t.frames.size();
  return absl::StrFormat(
      "# %s - SIMULATED object model\n\n"
      "This model is **simulated**: no robot, camera or classifier was involved. It exists so\n"
      "that rubid, rubictl and the demo run end to end before a trained model is available.\n"
      "Its accuracy numbers say nothing about real objects.\n\n"
      "## How it was made\n\n"
      "`rubi-sim` (models/aor/sim.h documents the generative process): %d objects with toy\n"
      "names, each confusable with 1-3 sibling objects; per object and arm a smooth per-angle\n"
      "distinctiveness profile (random low-frequency cosines, squared, mapped to [0.05, 0.9])\n"
      "damped by a grasp-independent gripper occlusion at the range ends; per-view beliefs\n"
      "drawn from a Dirichlet (concentration %.3g) whose mean mixes the true label, the\n"
      "siblings and a uniform rest; per-track angle shift, quality and concentration nuisance\n"
      "(larger on test tracks); adjacent frames smoothed.\n\n"
      "- seed: %d\n"
      "- train tracks: %d per object and arm (%d tracks, %d frames)\n"
      "- test tracks: %d per object and arm (%d tracks, %d frames)\n"
      "- frames every pi/%d over [0, pi] on both arms\n"
      "- observation model: empirical P(argmax | true label, angle bin), %d bins per arm,\n"
      "  Laplace-smoothed, from the train tracks only\n"
      "- Dirichlet parameters: %s\n"
      "- learned policies: none\n\n"
      "## Measured\n\n"
      "- single-view accuracy, train tracks: %.3f\n"
      "- single-view accuracy, test tracks: %.3f\n",
      opt.model_name, opt.num_objects, opt.concentration, opt.seed, opt.train_tracks_per_arm,
      world.train.size(), train_frames, opt.test_tracks_per_arm, world.test.size(), test_frames,
      opt.frame_steps, opt.observation_bins,
      opt.fit_dirichlet
          ? absl::StrFormat("maximum-likelihood fit (FitDirichlet, %d iterations) per (slot, "
                            "object) on %d beliefs reached in that slot",
                            opt.dirichlet_iterations, opt.dirichlet_samples)
          : std::string("none (not fitted)"),
      SingleViewAccuracy(world.train), SingleViewAccuracy(world.test));
}

}  // namespace rubi::aor
