// LatencyHistogram: a log-bucketed histogram of non-negative integers
// (rubi-loadgen records nanoseconds) with bounded relative error, for
// percentiles of millions of samples in constant memory.
//
// Values below 256 have a bucket each (exact). Above, every power of two is
// split into 128 equal buckets, so a bucket is at most 1/128 (0.78%) of its
// lower bound wide; values from 2^40 (~18 min in ns) on share the last
// bucket. A percentile is the nearest rank (the smallest recorded value v
// such that at least q of the samples are <= v) reported as the upper bound
// of v's bucket, clamped to [min, max] of the recorded values: never below
// the true value, at most 0.78% above it, exact below 256, and p100 == max.
//
// Why our own: Debian 12 has no HdrHistogram C library installed here, and
// prometheus-cpp's Histogram has fixed, caller-chosen buckets and no
// percentile query. Not thread-safe (rubi-loadgen guards each with its
// kind's mutex).
#ifndef RUBI_LOADTEST_LOADGEN_HISTOGRAM_H_
#define RUBI_LOADTEST_LOADGEN_HISTOGRAM_H_

#include <cstdint>
#include <vector>

namespace rubi::loadgen {

class LatencyHistogram {
 public:
  static constexpr int kSubBits = 8;  // 256 exact values, then 128 buckets per octave
  static constexpr int kMaxBits = 40;

  LatencyHistogram();

  // Negative values count as 0.
  void Record(int64_t value);
  void Merge(const LatencyHistogram& other);

  uint64_t count() const { return count_; }
  int64_t min() const { return count_ == 0 ? 0 : min_; }
  int64_t max() const { return count_ == 0 ? 0 : max_; }
  double mean() const { return count_ == 0 ? 0.0 : sum_ / static_cast<double>(count_); }
  // q in [0, 1]; 0 when empty.
  int64_t Percentile(double q) const;

  // Bucket arithmetic, public for the unit test.
  static int BucketOf(int64_t value);
  static int64_t BucketUpperBound(int bucket);  // largest value in the bucket
  static int NumBuckets();

 private:
  std::vector<uint64_t> counts_;
  uint64_t count_ = 0;
  int64_t min_ = 0, max_ = 0;
  double sum_ = 0.0;
};

}  // namespace rubi::loadgen

#endif  // RUBI_LOADTEST_LOADGEN_HISTOGRAM_H_
