#include <map>

#include "gtest/gtest.h"
#include "models/analytics/rubigram.h"
#include "tests/unit/analytics_test_util.h"

namespace rubi::analytics {
namespace {

using testing::MakeActivity;
using testing::MakeSighting;
using testing::T;

// Three intervals, three people (plus D, seen once):
//   i1 [0, 10)    10 s  {A, B, D}
//   i2 [20, 40)   20 s  {A, B, C}
//   i3 [50, 120)  70 s  {C} + an unknown face
// An idle interval with A and a sighting outside the range must not count.
class RubiGramTest : public ::testing::Test {
 protected:
  void SetUp() override {
    activities_ = {MakeActivity("i1", "Bus Song", 0, 10, ActivityKind::kSong),
                   MakeActivity("i2", "Fruits Game", 20, 40),
                   MakeActivity("i3", "Give and Take", 50, 120, ActivityKind::kGiveAndTake),
                   MakeActivity("idle", "Idle", 130, 200, ActivityKind::kIdle),
                   MakeActivity("late", "Fruits Game", 1000, 1010)};
    for (const char* p : {"A", "B", "D"}) sightings_.push_back(MakeSighting(p, "i1", 1));
    sightings_.push_back(MakeSighting("A", "i1", 2));  // repeats do not add weight
    for (const char* p : {"A", "B", "C"}) sightings_.push_back(MakeSighting(p, "i2", 25));
    sightings_.push_back(MakeSighting("C", "i3", 60));
    sightings_.push_back(MakeSighting("", "i3", 61));
    sightings_.push_back(MakeSighting("A", "idle", 150));
    sightings_.push_back(MakeSighting("B", "late", 1001));
    range_ = {T(0), T(500)};
  }

  RubiGram Compute(Weighting w, uint32_t min_support) {
    absl::StatusOr<PresenceTable> table = BuildPresenceTable(activities_, sightings_, range_);
    EXPECT_TRUE(table.ok()) << table.status();
    return ComputeRubiGram(*table, {w, min_support});
  }

  std::map<std::string, const RubiGramNode*> Nodes(const RubiGram& g) {
    std::map<std::string, const RubiGramNode*> m;
    for (const auto& n : g.nodes) m[n.person_id] = &n;
    return m;
  }
  const RubiGramEdge& Edge(const RubiGram& g, const std::string& a, const std::string& b) {
    for (const auto& e : g.edges) {
      if (g.nodes[e.a].person_id == a && g.nodes[e.b].person_id == b) return e;
    }
    ADD_FAILURE() << "no edge " << a << "-" << b;
    return g.edges.front();
  }

  std::vector<Activity> activities_;
  std::vector<Sighting> sightings_;
  TimeRange range_;
};

TEST_F(RubiGramTest, IntervalWeightingByHand) {
  RubiGram g = Compute(Weighting::kIntervals, 2);  // drops D (1 interval)
  EXPECT_EQ(g.total_intervals, 3u);
  EXPECT_DOUBLE_EQ(g.total_seconds, 100.0);
  ASSERT_EQ(g.nodes.size(), 3u);
  auto n = Nodes(g);
  ASSERT_FALSE(n.contains("D"));
  ASSERT_FALSE(n.contains(""));
  EXPECT_DOUBLE_EQ(n["A"]->p, 2.0 / 3);
  EXPECT_DOUBLE_EQ(n["B"]->p, 2.0 / 3);
  EXPECT_DOUBLE_EQ(n["C"]->p, 2.0 / 3);
  EXPECT_EQ(n["A"]->intervals, 2u);
  EXPECT_DOUBLE_EQ(n["A"]->seconds_with_rubi, 30.0);
  EXPECT_DOUBLE_EQ(n["C"]->seconds_with_rubi, 90.0);
  ASSERT_EQ(g.edges.size(), 3u);
  // P(A,B) = 2/3 -> 2/3 - 4/9 = +2/9 (together more than chance).
  EXPECT_DOUBLE_EQ(Edge(g, "A", "B").p_joint, 2.0 / 3);
  EXPECT_NEAR(Edge(g, "A", "B").chance_corrected, 2.0 / 9, 1e-12);
  EXPECT_EQ(Edge(g, "A", "B").intervals_together, 2u);
  EXPECT_DOUBLE_EQ(Edge(g, "A", "B").seconds_together, 30.0);
  // P(A,C) = 1/3 -> 1/3 - 4/9 = -1/9 (less than chance).
  EXPECT_DOUBLE_EQ(Edge(g, "A", "C").p_joint, 1.0 / 3);
  EXPECT_NEAR(Edge(g, "A", "C").chance_corrected, -1.0 / 9, 1e-12);
  EXPECT_NEAR(Edge(g, "B", "C").chance_corrected, -1.0 / 9, 1e-12);
}

TEST_F(RubiGramTest, SecondsWeightingByHand) {
  RubiGram g = Compute(Weighting::kSeconds, 2);
  auto n = Nodes(g);
  // W = 100 s; A and B: 30 s, C: 90 s.
  EXPECT_DOUBLE_EQ(n["A"]->p, 0.3);
  EXPECT_DOUBLE_EQ(n["B"]->p, 0.3);
  EXPECT_DOUBLE_EQ(n["C"]->p, 0.9);
  // A-B: 0.3 - 0.09 = +0.21; A-C: 0.2 - 0.27 = -0.07.
  EXPECT_DOUBLE_EQ(Edge(g, "A", "B").p_joint, 0.3);
  EXPECT_NEAR(Edge(g, "A", "B").chance_corrected, 0.21, 1e-12);
  EXPECT_DOUBLE_EQ(Edge(g, "A", "C").p_joint, 0.2);
  EXPECT_NEAR(Edge(g, "A", "C").chance_corrected, -0.07, 1e-12);
  EXPECT_NEAR(Edge(g, "B", "C").chance_corrected, -0.07, 1e-12);
}

TEST_F(RubiGramTest, MinSupportKeepsDenominatorsAndZeroKeepsEveryoneSeen) {
  RubiGram g = Compute(Weighting::kIntervals, 0);
  ASSERT_EQ(g.nodes.size(), 4u);  // A, B, C, D; never the unknown face
  EXPECT_EQ(g.edges.size(), 6u);
  auto n = Nodes(g);
  EXPECT_DOUBLE_EQ(n["D"]->p, 1.0 / 3);
  EXPECT_DOUBLE_EQ(n["A"]->p, 2.0 / 3);  // unchanged by D's presence
  // C and D never met: P = 0, corrected = -(2/3)(1/3).
  EXPECT_EQ(Edge(g, "C", "D").intervals_together, 0u);
  EXPECT_NEAR(Edge(g, "C", "D").chance_corrected, -2.0 / 9, 1e-12);
  EXPECT_TRUE(Compute(Weighting::kIntervals, 3).nodes.empty());
}

TEST_F(RubiGramTest, RangeClipsDurationsAndSightings) {
  range_ = {T(0), T(90)};  // i3 contributes 40 of its 70 s
  RubiGram g = Compute(Weighting::kSeconds, 2);
  EXPECT_DOUBLE_EQ(g.total_seconds, 70.0);
  EXPECT_DOUBLE_EQ(Nodes(g)["C"]->p, 60.0 / 70.0);
  range_ = {T(30), T(500)};  // i1 out; i2's sightings at t=25 out, so i2 is empty
  g = Compute(Weighting::kIntervals, 0);
  EXPECT_EQ(g.total_intervals, 2u);
  ASSERT_EQ(g.nodes.size(), 1u);
  EXPECT_EQ(g.nodes[0].person_id, "C");
  EXPECT_DOUBLE_EQ(g.nodes[0].p, 0.5);
}

TEST_F(RubiGramTest, ReversedRangeIsInvalidArgument) {
  range_ = {T(100), T(0)};
  EXPECT_EQ(BuildPresenceTable(activities_, sightings_, range_).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(RubiGram, EmptyDataGivesNoNodes) {
  absl::StatusOr<PresenceTable> t = PresenceTable::Create({"A", "B"});
  ASSERT_TRUE(t.ok());
  RubiGram g = ComputeRubiGram(*t, {});
  EXPECT_EQ(g.total_intervals, 0u);
  EXPECT_TRUE(g.nodes.empty());
  EXPECT_TRUE(g.edges.empty());
  // Zero-length intervals only: no weight under kSeconds.
  ASSERT_TRUE(t->AddInterval(0.0).ok());
  ASSERT_TRUE(t->MarkSeen(0, 1).ok());
  EXPECT_TRUE(ComputeRubiGram(*t, {Weighting::kSeconds, 0}).nodes.empty());
  EXPECT_EQ(ComputeRubiGram(*t, {Weighting::kIntervals, 0}).nodes.size(), 1u);
}

TEST(PresenceTable, ValidatesInput) {
  EXPECT_EQ(PresenceTable::Create({"A", "A"}).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(PresenceTable::Create({"A", ""}).status().code(), absl::StatusCode::kInvalidArgument);
  absl::StatusOr<PresenceTable> t = PresenceTable::Create({"A"});
  ASSERT_TRUE(t.ok());
  EXPECT_EQ(t->AddInterval(-1).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(t->AddInterval(INFINITY).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(t->MarkSeen(0, 0).code(), absl::StatusCode::kInvalidArgument);  // no rows yet
  ASSERT_TRUE(t->AddInterval(5).ok());
  EXPECT_EQ(t->MarkSeen(0, 1).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_TRUE(t->MarkSeen(0, 0).ok());
  EXPECT_TRUE(t->Seen(0, 0));
}

TEST(PresenceTable, ManyPeopleSpanWords) {
  std::vector<std::string> ids;
  for (int i = 0; i < 130; ++i) ids.push_back("p" + std::to_string(1000 + i));
  absl::StatusOr<PresenceTable> t = PresenceTable::Create(ids);
  ASSERT_TRUE(t.ok());
  ASSERT_TRUE(t->AddInterval(1).ok());
  ASSERT_TRUE(t->AddInterval(1).ok());
  for (size_t p : {0u, 64u, 129u}) ASSERT_TRUE(t->MarkSeen(0, p).ok());
  ASSERT_TRUE(t->MarkSeen(1, 129).ok());
  RubiGram g = ComputeRubiGram(*t, {});
  ASSERT_EQ(g.nodes.size(), 3u);
  EXPECT_EQ(g.nodes[2].person_id, "p1129");
  EXPECT_DOUBLE_EQ(g.nodes[2].p, 1.0);
  EXPECT_DOUBLE_EQ(g.edges[2].p_joint, 0.5);  // p1064-p1129
}

}  // namespace
}  // namespace rubi::analytics
