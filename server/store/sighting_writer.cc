#include "server/store/sighting_writer.h"

#include <algorithm>
#include <utility>

#include "absl/synchronization/notification.h"
#include "absl/time/clock.h"
#include "server/store/records.h"

namespace rubi::server {

SightingWriter::SightingWriter(CommitFn commit, SightingWriterOptions options)
    : commit_(std::move(commit)), options_(options) {
  thread_ = std::thread([this] { Loop(); });
}

SightingWriter::~SightingWriter() {
  {
    absl::MutexLock lock(&mu_);
    stopping_ = true;
  }
  thread_.join();
}

int64_t SightingWriter::batches() const {
  absl::MutexLock lock(&mu_);
  return batches_;
}

void SightingWriter::Enqueue(std::unique_ptr<Entry> e) {
  const size_t n = e->rows->size();
  absl::MutexLock lock(&mu_);
  auto has_room = [this, n]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    return queued_rows_ == 0 || queued_rows_ + n <= options_.max_queued_rows;
  };
  mu_.Await(absl::Condition(&has_room));
  queued_rows_ += n;
  queue_.push_back(std::move(e));
}

void SightingWriter::Submit(std::vector<SightingRecord> rows, Done done, Admit admit) {
  if (rows.empty()) {
    std::move(done)(std::vector<int64_t>());
    return;
  }
  auto e = std::make_unique<Entry>();
  e->owned = std::move(rows);
  e->rows = &e->owned;
  e->done = std::move(done);
  e->admit = std::move(admit);
  Enqueue(std::move(e));
}

SightingWriter::Ids SightingWriter::Write(const std::vector<SightingRecord>& rows) {
  if (rows.empty()) return std::vector<int64_t>();
  Ids result = absl::UnknownError("the sighting writer never answered");
  absl::Notification finished;
  auto e = std::make_unique<Entry>();
  e->rows = &rows;
  e->done = [&result, &finished](Ids ids) {
    result = std::move(ids);
    finished.Notify();
  };
  Enqueue(std::move(e));
  finished.WaitForNotification();
  return result;
}

void SightingWriter::Loop() {
  for (;;) {
    std::vector<std::unique_ptr<Entry>> batch;
    {
      absl::MutexLock lock(&mu_);
      auto ready = [this]()
                       ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return !queue_.empty() || stopping_; };
      mu_.Await(absl::Condition(&ready));
      if (queue_.empty()) return;  // stopping, and everything is committed
      size_t rows = 0;
      while (!queue_.empty()) {
        const size_t n = queue_.front()->rows->size();
        if (!batch.empty() && rows + n > options_.max_batch_rows) break;
        rows += n;
        batch.push_back(std::move(queue_.front()));
        queue_.pop_front();
      }
      // The rows stay referenced until the commit is done, but admitting the
      // next frames now lets them queue behind this fsync.
      queued_rows_ -= rows;
      ++batches_;
    }
    // Submissions nobody waits for any more are answered now, unwritten.
    const absl::Time answer_by = absl::Now() + last_commit_;
    size_t kept = 0;
    for (size_t i = 0; i < batch.size(); ++i) {
      if (batch[i]->admit) {
        if (absl::Status s = batch[i]->admit(answer_by); !s.ok()) {
          std::move(batch[i]->done)(std::move(s));
          continue;
        }
      }
      if (kept != i) batch[kept] = std::move(batch[i]);
      ++kept;
    }
    batch.resize(kept);
    if (batch.empty()) continue;
    std::vector<const std::vector<SightingRecord>*> view;
    view.reserve(batch.size());
    for (const auto& e : batch) view.push_back(e->rows);
    const absl::Time began = absl::Now();
    std::vector<Ids> results = commit_(view);
    last_commit_ = absl::Now() - began;
    if (options_.on_commit) {
      size_t rows = 0;
      for (const auto* r : view) rows += r->size();
      const bool ok =
          results.size() == view.size() &&
          std::all_of(results.begin(), results.end(), [](const Ids& r) { return r.ok(); });
      options_.on_commit(last_commit_, rows, ok);
    }
    for (size_t i = 0; i < batch.size(); ++i) {
      Ids r = i < results.size()
                  ? std::move(results[i])
                  : Ids(absl::InternalError("store: the batch commit returned too few results"));
      std::move(batch[i]->done)(std::move(r));
    }
  }
}

}  // namespace rubi::server
