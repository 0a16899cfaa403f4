// rubi-loadgen's LatencyHistogram: bucket arithmetic and percentiles against
// hand-computed values.
#include "loadtest/loadgen_histogram.h"

#include <gtest/gtest.h>

namespace rubi::loadgen {
namespace {

TEST(LoadgenHistogram, EmptyIsZero) {
  LatencyHistogram h;
  EXPECT_EQ(h.count(), 0u);
  EXPECT_EQ(h.Percentile(0.5), 0);
  EXPECT_EQ(h.max(), 0);
}

TEST(LoadgenHistogram, NearestRankOnOneToHundred) {
  LatencyHistogram h;
  for (int v = 100; v >= 1; --v) h.Record(v);  // order must not matter
  EXPECT_EQ(h.count(), 100u);
  // Nearest rank: ceil(q * 100)-th smallest value; exact below 256.
  EXPECT_EQ(h.Percentile(0.50), 50);
  EXPECT_EQ(h.Percentile(0.90), 90);
  EXPECT_EQ(h.Percentile(0.99), 99);
  EXPECT_EQ(h.Percentile(0.999), 100);  // ceil(99.9) = 100
  EXPECT_EQ(h.Percentile(0.0), 1);
  EXPECT_EQ(h.Percentile(1.0), 100);
  EXPECT_EQ(h.min(), 1);
  EXPECT_EQ(h.max(), 100);
  EXPECT_DOUBLE_EQ(h.mean(), 50.5);
}

TEST(LoadgenHistogram, RankOfPoint999OnAThousand) {
  LatencyHistogram h;
  for (int v = 1; v <= 1000; ++v) h.Record(v);
  // 0.999 * 1000 = 999 exactly (not 1000 from binary rounding).
  // 999 lies in the bucket [996, 999] (width 4 in 512..1023): reported as 999.
  EXPECT_EQ(h.Percentile(0.999), 999);
  EXPECT_EQ(h.Percentile(1.0), 1000);
}

TEST(LoadgenHistogram, BucketBoundaries) {
  // 256 exact buckets, then 128 per power of two.
  EXPECT_EQ(LatencyHistogram::BucketOf(255), 255);
  EXPECT_EQ(LatencyHistogram::BucketOf(256), 256);
  EXPECT_EQ(LatencyHistogram::BucketOf(257), 256);  // 256..257 share a width-2 bucket
  EXPECT_EQ(LatencyHistogram::BucketUpperBound(256), 257);
  EXPECT_EQ(LatencyHistogram::BucketOf(511), 383);
  EXPECT_EQ(LatencyHistogram::BucketOf(512), 384);
  EXPECT_EQ(LatencyHistogram::BucketUpperBound(384), 515);  // width 4
  EXPECT_EQ(LatencyHistogram::BucketOf(-5), 0);
  // Everything from 2^40 on lands in the last bucket.
  EXPECT_EQ(LatencyHistogram::BucketOf(int64_t{1} << 50), LatencyHistogram::NumBuckets() - 1);
  // Every bucket's upper bound maps back to it, and the next value to the next bucket.
  for (int b = 0; b + 1 < LatencyHistogram::NumBuckets(); ++b) {
    const int64_t hi = LatencyHistogram::BucketUpperBound(b);
    ASSERT_EQ(LatencyHistogram::BucketOf(hi), b);
    ASSERT_EQ(LatencyHistogram::BucketOf(hi + 1), b + 1);
  }
}

TEST(LoadgenHistogram, LargeValuesWithinRelativeError) {
  LatencyHistogram h;
  // 2.5 ms, 40 ms, 1.2 s in ns: each alone, so every percentile is that value's bucket bound.
  for (int64_t v : {int64_t{2'500'000}, int64_t{40'000'000}, int64_t{1'200'000'000}}) {
    LatencyHistogram one;
    one.Record(v);
    one.Record(v + 1);
    const int64_t p = one.Percentile(0.5);
    EXPECT_GE(p, v);
    EXPECT_LE(static_cast<double>(p), static_cast<double>(v) * (1 + 1.0 / 128));
    h.Merge(one);
  }
  EXPECT_EQ(h.count(), 6u);
  EXPECT_EQ(h.max(), 1'200'000'001);
  EXPECT_EQ(h.min(), 2'500'000);
  // Ranks 3 and 4 of 6 are the 40 ms pair.
  EXPECT_GE(h.Percentile(0.5), 40'000'000);
  EXPECT_LT(h.Percentile(0.5), 40'400'000);
  EXPECT_EQ(h.Percentile(1.0), 1'200'000'001);
}

TEST(LoadgenHistogram, PercentilesClampedToMinAndMax) {
  LatencyHistogram h;
  h.Record(1000);  // bucket [1000, 1003]: its upper bound is clamped to max
  EXPECT_EQ(h.Percentile(0.5), 1000);
  EXPECT_EQ(h.Percentile(0.999), 1000);
}

}  // namespace
}  // namespace rubi::loadgen
