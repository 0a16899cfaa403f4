// SightingWriter: group commit for sightings. Frames submit their rows; one
// committer thread writes everything queued since its last commit in ONE
// transaction (one fsync under synchronous=FULL), then calls each frame's
// completion with that frame's ids - so an acknowledged sighting is durable,
// and N concurrent frames cost one fsync instead of N.
//
// Why a committer thread rather than LevelDB's writer queue (the caller at
// the head commits for everyone behind it): in rubid the callers are the
// WorkerPool's threads, one per core. With a writer queue each of them would
// sit in fsync instead of analysing the next frame, and a batch could never
// hold more frames than there are pool threads (2 on the reference machine).
// Handing the rows over and returning lets the pool keep analysing while the
// disk syncs, and every frame that finished analysis during one fsync shares
// the next transaction, whatever the pool size.
//
// Contract:
//   - Completions run on the committer thread, in submission order, after the
//     transaction holding their rows committed (or failed). They must be quick
//     and must never call Submit/Write (the committer would wait on itself).
//   - Batches: FIFO; a batch takes whole submissions until adding the next
//     would exceed max_batch_rows (a single larger submission is its own
//     batch), so one transaction stays short.
//   - Bounded queue: Submit blocks while max_queued_rows rows are waiting
//     (backpressure onto the analysing threads; an oversized submission is
//     admitted once the queue is empty).
//   - Results: `commit` returns one result per submission of the batch. The
//     store backend's commit function isolates each submission in a
//     savepoint, so a submission whose rows fail (e.g. a person deleted
//     meanwhile) fails alone; a failed BEGIN or COMMIT fails every submission
//     of the batch and writes none of it.
//   - Admission: a submission may carry `admit`, asked right before the
//     transaction that would hold its rows with the time the answer could
//     go out (now + the previous transaction's duration). A non-OK answer
//     (the frame's call was cancelled or will miss its deadline,
//     server/frame_call.h) completes it with that status, ahead of the
//     batch, and its rows are not written.
//   - The destructor commits what is queued, then joins. Thread-safe.
#ifndef RUBI_SERVER_STORE_SIGHTING_WRITER_H_
#define RUBI_SERVER_STORE_SIGHTING_WRITER_H_

#include <cstdint>
#include <deque>
#include <functional>
#include <span>
#include <thread>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/functional/any_invocable.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"

namespace rubi::server {

struct SightingRecord;

struct SightingWriterOptions {
  size_t max_batch_rows = 4096;
  size_t max_queued_rows = 32768;
  // Called on the committer thread after every batch transaction with its
  // duration (BEGIN to COMMIT, savepoints included), the rows it held and
  // whether every submission of it was written; must be quick (a metric).
  std::function<void(absl::Duration elapsed, size_t rows, bool ok)> on_commit;
};

class SightingWriter {
 public:
  using Ids = absl::StatusOr<std::vector<int64_t>>;
  using Done = absl::AnyInvocable<void(Ids) &&>;
  // OK to write the rows; otherwise the status the submission completes with.
  using Admit = std::function<absl::Status(absl::Time answer_by)>;
  // Writes `batch` in one transaction; returns one result per entry, in order.
  using CommitFn =
      std::function<std::vector<Ids>(std::span<const std::vector<SightingRecord>* const> batch)>;

  SightingWriter(CommitFn commit, SightingWriterOptions options = {});
  ~SightingWriter();
  SightingWriter(const SightingWriter&) = delete;
  SightingWriter& operator=(const SightingWriter&) = delete;

  // Queues `rows`; `done` gets their ids once committed. Empty rows complete
  // at once, on the calling thread, with no ids.
  void Submit(std::vector<SightingRecord> rows, Done done, Admit admit = nullptr);
  // Submit and wait; `rows` is not copied.
  Ids Write(const std::vector<SightingRecord>& rows);

  // Transactions attempted so far (tests, metrics).
  int64_t batches() const;

 private:
  struct Entry {
    const std::vector<SightingRecord>* rows;  // into `owned`, or the caller's (Write)
    std::vector<SightingRecord> owned;
    Done done;
    Admit admit;
  };
  void Enqueue(std::unique_ptr<Entry> e);
  void Loop();

  CommitFn commit_;
  const SightingWriterOptions options_;
  mutable absl::Mutex mu_;
  std::deque<std::unique_ptr<Entry>> queue_ ABSL_GUARDED_BY(mu_);
  size_t queued_rows_ ABSL_GUARDED_BY(mu_) = 0;
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  int64_t batches_ ABSL_GUARDED_BY(mu_) = 0;
  absl::Duration last_commit_ = absl::ZeroDuration();  // committer thread only
  std::thread thread_;
};

}  // namespace rubi::server

#endif  // RUBI_SERVER_STORE_SIGHTING_WRITER_H_
