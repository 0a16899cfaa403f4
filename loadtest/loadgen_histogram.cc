#include "loadtest/loadgen_histogram.h"

#include <algorithm>
#include <bit>
#include <cmath>

namespace rubi::loadgen {
namespace {

constexpr int64_t kExact = int64_t{1} << LatencyHistogram::kSubBits;  // 256
constexpr int64_t kHalf = kExact / 2;                                 // buckets per octave
constexpr int64_t kLargest = (int64_t{1} << LatencyHistogram::kMaxBits) - 1;

}  // namespace

LatencyHistogram::LatencyHistogram() : counts_(static_cast<size_t>(NumBuckets()), 0) {}

int LatencyHistogram::NumBuckets() {
  return static_cast<int>(kExact + (kMaxBits - kSubBits) * kHalf);
}

int LatencyHistogram::BucketOf(int64_t value) {
  value = std::clamp<int64_t>(value, 0, kLargest);
  if (value < kExact) return static_cast<int>(value);
  const int msb = std::bit_width(static_cast<uint64_t>(value)) - 1;
  const int shift = msb - (kSubBits - 1);  // leaves a mantissa in [128, 256)
  const int64_t mantissa = value >> shift;
  return static_cast<int>(kExact + (shift - 1) * kHalf + (mantissa - kHalf));
}

int64_t LatencyHistogram::BucketUpperBound(int bucket) {
  if (bucket < kExact) return bucket;
  const int64_t k = bucket - kExact;
  const int shift = static_cast<int>(k / kHalf) + 1;
  const int64_t mantissa = kHalf + k % kHalf;
  return ((mantissa + 1) << shift) - 1;
}

void LatencyHistogram::Record(int64_t value) {
  value = std::max<int64_t>(value, 0);
  ++counts_[static_cast<size_t>(BucketOf(value))];
  if (count_ == 0 || value < min_) min_ = value;
  if (count_ == 0 || value > max_) max_ = value;
  ++count_;
  sum_ += static_cast<double>(value);
}

void LatencyHistogram::Merge(const LatencyHistogram& other) {
  if (other.count_ == 0) return;
  for (size_t i = 0; i < counts_.size(); ++i) counts_[i] += other.counts_[i];
  if (count_ == 0 || other.min_ < min_) min_ = other.min_;
  if (count_ == 0 || other.max_ > max_) max_ = other.max_;
  count_ += other.count_;
  sum_ += other.sum_;
}

int64_t LatencyHistogram::Percentile(double q) const {
  if (count_ == 0) return 0;
  q = std::clamp(q, 0.0, 1.0);
  // Nearest rank, at least the first sample. The epsilon keeps 0.999 * 1000
  // (999.0000000000001 in binary) at rank 999.
  uint64_t rank = static_cast<uint64_t>(std::ceil(q * static_cast<double>(count_) - 1e-9));
  rank = std::clamp<uint64_t>(rank, 1, count_);
  uint64_t seen = 0;
  for (size_t i = 0; i < counts_.size(); ++i) {
    seen += counts_[i];
    if (seen >= rank) {
      return std::clamp(BucketUpperBound(static_cast<int>(i)), min_, max_);
    }
  }
  return max_;
}

}  // namespace rubi::loadgen
