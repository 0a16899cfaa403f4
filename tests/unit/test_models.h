// Small ObjectModels built in code, for unit tests (header-only; any test may
// include it). Everything is deterministic and documented so that tests can
// compute expected values by hand:
//   - labels "obj0", "obj1", ...;
//   - both arms range over [min_angle, max_angle] (default [0, pi]);
//   - default actions: relative offsets {-pi/4, -pi/8, +pi/8, +pi/4};
//   - obs_bins > 0 adds the same observation model to the arms in obs_arms:
//     in bin b the classifier is right with probability
//     acc_b = 1/C + (1 - 1/C) * b / bins and spreads the rest evenly
//     (bin 0 is uninformative, higher bins are better);
//   - dirichlet adds alpha[s][o][l] = 1 + 4 * (l == o) for every slot s,
//     with log_norm filled in.
#ifndef RUBI_TESTS_UNIT_TEST_MODELS_H_
#define RUBI_TESTS_UNIT_TEST_MODELS_H_

#include <memory>
#include <numbers>
#include <string>
#include <vector>

#include "models/aor/object_model.h"

namespace rubi::aor::testing {

struct TestModelSpec {
  int num_labels = 3;
  ActionKind kind = ActionKind::kRelative;
  std::vector<double> actions = {-std::numbers::pi / 4, -std::numbers::pi / 8, std::numbers::pi / 8,
                                 std::numbers::pi / 4};
  double min_angle = 0.0;
  double max_angle = std::numbers::pi;
  int obs_bins = 0;
  std::vector<Arm> obs_arms = {Arm::kLeft, Arm::kRight};
  bool dirichlet = false;
  std::string name = "test";
};

inline ObjectModel MakeTestModel(const TestModelSpec& spec = {}) {
  ObjectModel m;
  m.name = spec.name;
  m.description = "unit-test model";
  m.provenance = "built in code by tests/unit/test_models.h";
  for (int i = 0; i < spec.num_labels; ++i) m.labels.push_back("obj" + std::to_string(i));
  m.actions.kind = spec.kind;
  m.actions.values = spec.actions;
  for (auto& r : m.arm_range) r = AngleRange{spec.min_angle, spec.max_angle};
  const int C = spec.num_labels;
  if (spec.obs_bins > 0) {
    ObservationModel ob;
    ob.num_bins = spec.obs_bins;
    ob.num_labels = C;
    for (int b = 0; b < spec.obs_bins; ++b) {
      const double acc = 1.0 / C + (1.0 - 1.0 / C) * b / spec.obs_bins;
      for (int c = 0; c < C; ++c) {
        for (int p = 0; p < C; ++p) {
          ob.probs.push_back(static_cast<float>(p == c ? acc : (1.0 - acc) / (C - 1)));
        }
      }
    }
    for (Arm arm : spec.obs_arms) m.observation[static_cast<int>(arm)] = ob;
  }
  if (spec.dirichlet) {
    DirichletParams d;
    d.num_slots = static_cast<int>(spec.actions.size()) + 1;
    d.num_labels = C;
    for (int s = 0; s < d.num_slots; ++s) {
      for (int o = 0; o < C; ++o) {
        for (int l = 0; l < C; ++l) d.alpha.push_back(l == o ? 5.0 : 1.0);
      }
    }
    d.ComputeNormalisers();
    m.dirichlet = std::move(d);
  }
  return m;
}

inline std::shared_ptr<const ObjectModel> MakeSharedTestModel(const TestModelSpec& spec = {}) {
  return std::make_shared<const ObjectModel>(MakeTestModel(spec));
}

// A view belief with `p` on `label` and the rest spread evenly.
inline std::vector<float> PeakedBelief(int num_labels, int label, float p = 0.8f) {
  std::vector<float> b(num_labels, (1.0f - p) / static_cast<float>(num_labels - 1));
  b[label] = p;
  return b;
}

}  // namespace rubi::aor::testing

#endif  // RUBI_TESTS_UNIT_TEST_MODELS_H_
