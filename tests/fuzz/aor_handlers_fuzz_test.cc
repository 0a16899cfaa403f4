// Fuzzing the ActiveRecognition request path in-process: server/handlers.h
// (which StartEpisode, Observe and EndEpisode - unary and StreamEpisode alike
// - go through) over a real EpisodeStore and two object models. Each
// iteration is one request with fields drawn from valid values, near misses
// and boundary values: arms and enums outside their range, unknown and
// malformed model names and episode ids, beliefs of every length holding
// NaN / Inf / denormals / negatives / zeros, wrist angles and steps at the
// extremes, huge top_k, image observations for a belief-only model. The
// store stays small so capacity is hit too.
// Property: OK, or one of the codes handlers.h / episode_store.h promise
// (INVALID_ARGUMENT, NOT_FOUND, FAILED_PRECONDITION, ABORTED,
// RESOURCE_EXHAUSTED) with a message; every OK answer is a proper
// distribution (finite, in [0, 1], sorted top-k, posterior summing to 1).
// Iterations share the store, so replay with RUBI_FUZZ_SEED + RUBI_FUZZ_ITERS
// (RUBI_FUZZ_ONLY gives the same request but not the same store).
#include <cmath>
#include <numeric>

#include "gtest/gtest.h"
#include "server/clock.h"
#include "server/episode_store.h"
#include "server/handlers.h"
#include "server/metrics.h"
#include "server/model_registry.h"
#include "tests/fuzz/fuzz_util.h"
#include "tests/unit/test_models.h"

namespace rubi::fuzz {
namespace {

using absl::StatusCode;
using server::Access;

std::shared_ptr<const aor::ObjectModel> Model(const std::string& name, int labels, int bins,
                                              bool dirichlet) {
  aor::testing::TestModelSpec spec;
  spec.name = name;
  spec.num_labels = labels;
  spec.obs_bins = bins;
  spec.dirichlet = dirichlet;
  return std::make_shared<const aor::ObjectModel>(aor::testing::MakeTestModel(spec));
}

class AorHandlersFuzz : public ::testing::Test {
 protected:
  void SetUp() override {
    auto reg =
        server::ModelRegistry::FromModels({Model("test", 3, 0, false), Model("rich", 5, 4, true)});
    ASSERT_TRUE(reg.ok()) << reg.status();
    models_ = *std::move(reg);
    server::EpisodeStoreOptions o;
    o.capacity = 24;
    o.tombstones = 64;
    o.idle_timeout = absl::Seconds(30);
    store_ = std::make_unique<server::EpisodeStore>(o, server::SystemClock::Get(),
                                                    metrics_.StoreHooks());
    handlers_ = std::make_unique<server::Handlers>(models_.get(), store_.get(), &metrics_,
                                                   server::SystemClock::Get(), 6, 1 << 16);
    for (const auto& m : models_->models()) {
      for (const auto& p : m->PolicyNames()) policies_.push_back(p);
    }
    policies_.push_back("");
  }

  v1::StartEpisodeRequest RandomStart(std::mt19937_64& rng) {
    v1::StartEpisodeRequest r;
    r.set_arm(static_cast<v1::Arm>(Coin(rng, 0.85) ? static_cast<int>(Below(rng, 3))
                                                   : static_cast<int>(InterestingInt(rng))));
    r.set_model(Coin(rng, 0.8) ? Pick(rng, std::vector<std::string>{"test", "rich"})
                               : InterestingString(rng, {"test", "rich"}));
    r.set_policy(Coin(rng, 0.8) ? Pick(rng, policies_) : InterestingString(rng, policies_));
    r.set_belief_update(static_cast<v1::BeliefUpdate>(
        Coin(rng, 0.85) ? static_cast<int>(Below(rng, 3)) : static_cast<int>(InterestingInt(rng))));
    if (Coin(rng, 0.5)) r.set_max_steps(static_cast<uint32_t>(InterestingInt(rng)));
    if (Coin(rng, 0.5)) r.set_confidence_stop(InterestingDouble(rng));
    if (Coin(rng, 0.5)) r.set_seed(static_cast<uint64_t>(InterestingInt(rng)));
    if (Coin(rng, 0.4)) r.set_initial_wrist_angle(InterestingDouble(rng));
    if (Coin(rng, 0.3)) r.set_non_repeated_visits(Coin(rng));
    return r;
  }

  std::vector<float> RandomBelief(std::mt19937_64& rng, size_t labels) {
    static const size_t kLengths[] = {0, 1, 2, 3, 4, 5, 6, 100, 100000};
    size_t n = Coin(rng, 0.6) ? labels : kLengths[Below(rng, std::size(kLengths))];
    std::vector<float> b(n);
    const int style = static_cast<int>(Below(rng, 4));
    for (float& v : b) {
      if (style == 0) {
        v = std::uniform_real_distribution<float>(0.01f, 1.0f)(rng);  // a plausible belief
      } else if (style == 1) {
        v = Coin(rng, 0.8) ? 0.2f : InterestingFloat(rng);  // one bad entry now and then
      } else {
        v = InterestingFloat(rng);
      }
    }
    return b;
  }

  absl::Status RandomObserve(std::mt19937_64& rng, v1::ObserveResponse* resp, size_t* labels) {
    v1::ObserveRequest r;
    std::string id =
        live_.empty() || Coin(rng, 0.2) ? InterestingString(rng, live_) : Pick(rng, live_);
    r.set_episode_id(id);
    auto it = labels_.find(id);
    *labels = it == labels_.end() ? 3 : it->second;
    r.set_wrist_angle(Coin(rng, 0.6) ? std::uniform_real_distribution<double>(0, 3.1)(rng)
                                     : InterestingDouble(rng));
    if (Coin(rng, 0.9)) {
      for (float v : RandomBelief(rng, *labels)) r.mutable_belief()->add_probabilities(v);
    } else if (Coin(rng)) {
      r.mutable_image()->mutable_image()->set_encoded(std::string(Below(rng, 64), '\xFF'));
    }
    if (Coin(rng, 0.3)) r.set_step(static_cast<uint32_t>(InterestingInt(rng)));
    if (Coin(rng, 0.3)) r.set_top_k(static_cast<uint32_t>(InterestingInt(rng)));
    r.set_include_posterior(Coin(rng));
    const Access access = Coin(rng, 0.9) ? Access::kUnary : Access::kStream;
    return handlers_->Observe(r, r.episode_id(), access, resp);
  }

  void CheckObserve(const v1::ObserveResponse& resp, size_t labels) {
    ASSERT_GT(resp.top_size(), 0);
    EXPECT_LE(static_cast<size_t>(resp.top_size()), labels);
    for (int i = 0; i < resp.top_size(); ++i) {
      const double p = resp.top(i).probability();
      EXPECT_TRUE(std::isfinite(p) && p >= 0 && p <= 1 + 1e-9) << p;
      EXPECT_LT(resp.top(i).label_index(), labels);
      if (i > 0) {
        EXPECT_GE(resp.top(i - 1).probability(), p);
      }
    }
    EXPECT_LT(resp.predicted_label_index(), labels);
    EXPECT_TRUE(std::isfinite(resp.confidence())) << resp.confidence();
    if (resp.posterior_size() > 0) {
      EXPECT_EQ(static_cast<size_t>(resp.posterior_size()), labels);
      double sum = 0;
      for (float p : resp.posterior()) {
        EXPECT_TRUE(std::isfinite(p) && p >= 0) << p;
        sum += p;
      }
      EXPECT_NEAR(sum, 1.0, 1e-4);
    }
    if (resp.has_next_action()) {
      EXPECT_TRUE(std::isfinite(resp.next_action().target_angle()));
    }
  }

  server::Metrics metrics_;
  std::unique_ptr<server::ModelRegistry> models_;
  std::unique_ptr<server::EpisodeStore> store_;
  std::unique_ptr<server::Handlers> handlers_;
  std::vector<std::string> policies_;
  std::vector<std::string> live_;
  std::map<std::string, size_t> labels_;
};

TEST_F(AorHandlersFuzz, RandomRequestSequences) {
  const auto allowed = {StatusCode::kInvalidArgument, StatusCode::kNotFound,
                        StatusCode::kFailedPrecondition, StatusCode::kAborted,
                        StatusCode::kResourceExhausted};
  int ok_observes = 0;
  ForEachIteration(Params(6000), [&](int, std::mt19937_64& rng) {
    const size_t op = Below(rng, 10);
    if (op < 3) {
      v1::StartEpisodeRequest req = RandomStart(rng);
      v1::StartEpisodeResponse resp;
      const Access binding = Coin(rng, 0.9) ? Access::kUnary : Access::kStream;
      absl::Status s = handlers_->StartEpisode(req, binding, &resp);
      ASSERT_TRUE(StatusAllowed(s, allowed)) << req.ShortDebugString();
      if (s.ok()) {
        EXPECT_TRUE(server::IsWellFormedEpisodeId(resp.episode_id())) << resp.episode_id();
        EXPECT_GE(resp.max_steps(), 1u);
        live_.push_back(resp.episode_id());
        labels_[resp.episode_id()] = resp.num_labels();
      }
    } else if (op < 9) {
      v1::ObserveResponse resp;
      size_t labels = 0;
      absl::Status s = RandomObserve(rng, &resp, &labels);
      ASSERT_TRUE(StatusAllowed(s, allowed));
      if (s.ok()) {
        ++ok_observes;
        CheckObserve(resp, labels);
      }
    } else {
      std::string id =
          live_.empty() || Coin(rng, 0.3) ? InterestingString(rng, live_) : Pick(rng, live_);
      v1::EndEpisodeResponse resp;
      const Access access = Coin(rng, 0.8) ? Access::kUnary : Access::kStream;
      absl::Status s = handlers_->EndEpisode(id, access, server::EndReason::kEnded, &resp);
      ASSERT_TRUE(StatusAllowed(s, allowed));
      if (s.ok()) {
        EXPECT_TRUE(std::isfinite(resp.summary().final_confidence()));
        std::erase(live_, id);
      }
    }
    EXPECT_LE(store_->size(), store_->capacity());
  });
  // Not a vacuous run: some requests got through to the belief fusion.
  if (Params(6000).only < 0 && Params(6000).iters >= 1000) {
    EXPECT_GT(ok_observes, 50);
  }
}

}  // namespace
}  // namespace rubi::fuzz
