// HistoryDb: schema, scans with their figures and rows, the job queue's
// guarantees (atomic claim, crash recovery, retries), retention, bad files.
#include <gtest/gtest.h>
#include <sqlite3.h>

#include <atomic>
#include <fstream>
#include <set>
#include <thread>

#include "diagnostics/history/history.h"
#include "tests/tests_common.h"

namespace combwatch {
namespace {
namespace fs = std::filesystem;

constexpr int64_t kSecond = 1'000'000'000;

Diagnosis SampleDiagnosis(const std::string& id, double ratio) {
  Diagnosis d;
  d.scan_id = id;
  d.robot = "r1";
  d.side = "A";
  ScanSummary& s = d.summary;
  s.frames = 24;
  s.rows = 3;
  s.pairs = 21;
  s.successes = 19;
  s.success_ratio = ratio;
  s.visible_pairs = 18;
  s.success_ratio_visible = ratio + 0.01;
  s.criterion_ratio = 0.97;
  s.correction_x = {0.11, 0.12, 0.01, 0.13, 19};
  s.correction_y = {0.21, 0.22, 0.02, 0.23, 19};
  s.correction_norm = {0.31, 0.32, 0.03, 0.33, 19};
  s.affine_deviation = {0.0041, 0.0042, 0.0001, 0.0043, 19};
  s.rotation_rad = {-0.0015, 0, 0, 0, 19};
  s.scale_deviation = {0.0025, 0, 0, 0, 19};
  s.shear = {0.0035, 0, 0, 0, 19};
  s.forward = {14, 0.93, {0.5, -0.25}};
  s.reverse = {7, 0.86, {-0.75, 0.125}};
  s.pixel_size_um = 40;
  s.rows_detail = {{0, 1, 8, 7, 1.0, {0.4, -0.2}}, {1, -1, 8, 7, 0.857, {-0.7, 0.1}}, {2, 1, 8, 7, 0.857, {0.6, -0.3}}};
  return d;
}

ScanRecord Record(const std::string& id, int64_t end_s, const std::string& robot = "r1") {
  ScanRecord r;
  r.scan_id = id;
  r.robot = robot;
  r.side = "A";
  r.start_ns = (end_s - 600) * kSecond;
  r.end_ns = end_s * kSecond;
  r.frames = 24;
  r.spool_dir = "/var/lib/combwatch/scans/" + id;
  r.spool_bytes = 1000 * end_s;
  r.health = "registration=OK";
  r.worst_health = "OK";
  return r;
}

std::unique_ptr<HistoryDb> OpenDb(const fs::path& path, HistoryOptions o = {}) {
  auto db = HistoryDb::Open(path, o);
  EXPECT_TRUE(db.ok()) << (db.ok() ? "" : db.error().message);
  return db.ok() ? std::move(*db) : nullptr;
}

TEST(History, CreatesAVersionedWalDatabase) {
  const fs::path path = testing::TempDir("history-create") / "history.sqlite";
  auto db = OpenDb(path);
  ASSERT_TRUE(db);
  sqlite3* raw = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &raw), SQLITE_OK);
  auto scalar = [&](const char* sql) {
    sqlite3_stmt* st = nullptr;
    sqlite3_prepare_v2(raw, sql, -1, &st, nullptr);
    sqlite3_step(st);
    std::string v = reinterpret_cast<const char*>(sqlite3_column_text(st, 0));
    sqlite3_finalize(st);
    return v;
  };
  EXPECT_EQ(scalar("PRAGMA user_version"), std::to_string(kHistorySchemaVersion));
  EXPECT_EQ(scalar("PRAGMA journal_mode"), "wal");
  sqlite3_close(raw);
  auto check = db->IntegrityCheck();
  ASSERT_TRUE(check.ok()) << check.error().message;
  EXPECT_EQ(*check, "ok");
}

TEST(History, ScanRoundTripsWithFiguresRowsAndSummaryJson) {
  const fs::path path = testing::TempDir("history-scan") / "history.sqlite";
  auto db = OpenDb(path);
  ASSERT_TRUE(db);
  const Diagnosis d = SampleDiagnosis("s1", 0.9);
  ASSERT_TRUE(db->RecordScan(Record("s1", 1000), &d).ok());
  auto found = db->FindScan("s1");
  ASSERT_TRUE(found.ok()) << found.error().message;
  ASSERT_TRUE(found->has_value());
  const ScanRecord& r = **found;
  EXPECT_EQ(r.robot, "r1");
  EXPECT_EQ(r.end_ns, 1000 * kSecond);
  EXPECT_EQ(r.outcome, ScanOutcome::kComplete);
  EXPECT_TRUE(r.has_summary);
  // The summary comes back as diagnostics.json's reader reads it: the same numbers.
  const nlohmann::json want = ToJson(d)["summary"];
  Diagnosis back;
  back.summary = r.summary;
  nlohmann::json got = ToJson(back)["summary"];
  got.erase("per_row");  // rows are their own table
  nlohmann::json want_no_rows = want;
  want_no_rows.erase("per_row");
  EXPECT_EQ(got, want_no_rows);
  ASSERT_EQ(r.summary.rows_detail.size(), 3u);
  EXPECT_EQ(r.summary.rows_detail[1].direction, -1);
  EXPECT_DOUBLE_EQ(r.summary.rows_detail[1].mean_correction_px[0], -0.7);
  auto json = db->SummaryJsonOf("s1");
  ASSERT_TRUE(json.ok());
  EXPECT_EQ(nlohmann::json::parse(*json), want);
  EXPECT_FALSE(db->FindScan("nope")->has_value());
}

// Under a bee carpet every successful pair may have measured the translation
// alone: no affine figure. Its columns are NULL for SQL readers, not 0 (a
// perfect mount); the correction, which those pairs did measure, is there.
TEST(History, AFigureNoPairMeasuredIsNull) {
  const fs::path path = testing::TempDir("history-null") / "history.sqlite";
  {
    auto db = OpenDb(path);
    ASSERT_TRUE(db);
    Diagnosis d = SampleDiagnosis("carpet", 0.5);
    d.summary.affine_deviation = {};
    d.summary.rotation_rad = {};
    d.summary.scale_deviation = {};
    d.summary.shear = {};
    ASSERT_TRUE(db->RecordScan(Record("carpet", 1000), &d).ok());
  }
  sqlite3* raw = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &raw), SQLITE_OK);
  sqlite3_stmt* st = nullptr;
  ASSERT_EQ(sqlite3_prepare_v2(raw,
                               "SELECT affine_deviation_median IS NULL, rotation_median_rad IS NULL, "
                               "shear_median IS NULL, correction_norm_median_px FROM scans WHERE scan_id = 'carpet'",
                               -1, &st, nullptr),
            SQLITE_OK);
  ASSERT_EQ(sqlite3_step(st), SQLITE_ROW);
  EXPECT_EQ(sqlite3_column_int(st, 0), 1);
  EXPECT_EQ(sqlite3_column_int(st, 1), 1);
  EXPECT_EQ(sqlite3_column_int(st, 2), 1);
  EXPECT_DOUBLE_EQ(sqlite3_column_double(st, 3), 0.31);
  sqlite3_finalize(st);
  sqlite3_close(raw);
}

TEST(History, RecordingAgainReplacesTheScanAndKeepsItsJob) {
  const fs::path path = testing::TempDir("history-replace") / "history.sqlite";
  auto db = OpenDb(path);
  ASSERT_TRUE(db);
  ScanRecord r = Record("s1", 1000);
  r.outcome = ScanOutcome::kInterrupted;
  ASSERT_TRUE(db->RecordScan(r).ok());  // no summary yet
  ASSERT_TRUE(db->EnqueueJob("s1", "local", "/out/s1", 5).ok());
  const Diagnosis d = SampleDiagnosis("s1", 0.8);
  r.outcome = ScanOutcome::kComplete;
  ASSERT_TRUE(db->RecordScan(r, &d).ok());
  auto scans = db->Scans();
  ASSERT_TRUE(scans.ok());
  ASSERT_EQ(scans->size(), 1u);
  EXPECT_EQ((*scans)[0].outcome, ScanOutcome::kComplete);
  EXPECT_DOUBLE_EQ((*scans)[0].summary.success_ratio, 0.8);
  EXPECT_TRUE(db->JobOf("s1")->has_value());
}

TEST(History, AScanAndItsJobCommitTogether) {
  const fs::path path = testing::TempDir("history-scan-job") / "history.sqlite";
  auto db = OpenDb(path);
  ASSERT_TRUE(db);
  const Diagnosis d = SampleDiagnosis("s1", 0.8);
  const HistoryDb::JobRequest job{"local", "/out/s1", 7};
  ASSERT_TRUE(db->RecordScan(Record("s1", 1000), &d, &job).ok());
  auto queued = db->JobOf("s1");
  ASSERT_TRUE(queued.ok());
  ASSERT_TRUE(queued->has_value());
  EXPECT_EQ((*queued)->state, JobState::kPending);
  EXPECT_EQ((*queued)->output_dir, "/out/s1");
  // Recording again (a retried write) keeps the one job.
  ASSERT_TRUE(db->RecordScan(Record("s1", 1000), &d, &job).ok());
  auto jobs = db->Jobs();
  ASSERT_TRUE(jobs.ok());
  EXPECT_EQ(jobs->size(), 1u);
  // A scan that cannot be recorded queues no job.
  ScanRecord nameless = Record("", 1001);
  EXPECT_FALSE(db->RecordScan(nameless, nullptr, &job).ok());
  jobs = db->Jobs();
  ASSERT_TRUE(jobs.ok());
  EXPECT_EQ(jobs->size(), 1u);
}

TEST(History, ScansFilterAndKeepTheNewestInOrder) {
  const fs::path path = testing::TempDir("history-list") / "history.sqlite";
  auto db = OpenDb(path);
  ASSERT_TRUE(db);
  for (int i = 0; i < 5; ++i) {
    const Diagnosis d = SampleDiagnosis("a" + std::to_string(i), 0.5 + 0.1 * i);
    ASSERT_TRUE(db->RecordScan(Record("a" + std::to_string(i), 1000 + i), &d).ok());
  }
  ASSERT_TRUE(db->RecordScan(Record("b0", 2000, "r2")).ok());
  auto last3 = db->Scans({3, "r1", ""});
  ASSERT_TRUE(last3.ok());
  ASSERT_EQ(last3->size(), 3u);
  EXPECT_EQ((*last3)[0].scan_id, "a2");
  EXPECT_EQ((*last3)[2].scan_id, "a4");
  EXPECT_EQ(db->Scans({0, "r2", ""})->size(), 1u);
  EXPECT_EQ(db->Scans()->size(), 6u);
  EXPECT_EQ(db->Scans({0, "", "B"})->size(), 0u);
}

// The success-drop rule reads a time window of diagnosed, complete scans:
// the window and the filter are the query's, not a loop over the newest N.
TEST(History, ScansSelectAnEndTimeWindowAndDiagnosedCompleteScans) {
  const fs::path path = testing::TempDir("history-window") / "history.sqlite";
  auto db = OpenDb(path);
  ASSERT_TRUE(db);
  for (int i = 0; i < 6; ++i) {
    const std::string id = "w" + std::to_string(i);
    const Diagnosis d = SampleDiagnosis(id, 0.9);
    ScanRecord r = Record(id, 1000 + 100 * i);
    if (i == 2) r.outcome = ScanOutcome::kInterrupted;
    ASSERT_TRUE(db->RecordScan(r, i == 4 ? nullptr : &d).ok());  // w4: never diagnosed
  }
  HistoryQuery q;
  q.from_ns = 1100 * kSecond;
  q.to_ns = 1400 * kSecond;  // inclusive at both ends: w1..w4
  auto window = db->Scans(q);
  ASSERT_TRUE(window.ok());
  ASSERT_EQ(window->size(), 4u);
  EXPECT_EQ(window->front().scan_id, "w1");
  EXPECT_EQ(window->back().scan_id, "w4");
  q.complete_with_summary = true;  // w2 interrupted, w4 without a diagnosis
  window = db->Scans(q);
  ASSERT_TRUE(window.ok());
  ASSERT_EQ(window->size(), 2u);
  EXPECT_EQ((*window)[0].scan_id, "w1");
  EXPECT_EQ((*window)[1].scan_id, "w3");
  HistoryQuery newest;
  newest.last = 1;
  newest.complete_with_summary = true;
  auto last = db->Scans(newest);
  ASSERT_TRUE(last.ok());
  ASSERT_EQ(last->size(), 1u);
  EXPECT_EQ(last->front().scan_id, "w5");
}

TEST(History, JobQueueClaimsOldestFirstAndNeverTwice) {
  const fs::path path = testing::TempDir("history-jobs") / "history.sqlite";
  auto db = OpenDb(path);
  ASSERT_TRUE(db);
  for (const char* id : {"s1", "s2"}) ASSERT_TRUE(db->RecordScan(Record(id, 1000)).ok());
  auto j1 = db->EnqueueJob("s1", "local", "/out/s1", 10);
  auto j2 = db->EnqueueJob("s2", "local", "/out/s2", 11);
  ASSERT_TRUE(j1.ok() && j2.ok());
  auto again = db->EnqueueJob("s1", "local", "/elsewhere", 12);
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(*again, *j1);  // one job per scan
  EXPECT_FALSE(db->EnqueueJob("unknown", "local", "/x", 1).ok());
  EXPECT_EQ(*db->PendingJobCount(), 2);

  auto c1 = db->ClaimNextJob(20);
  ASSERT_TRUE(c1.ok() && c1->has_value());
  EXPECT_EQ((*c1)->scan_id, "s1");
  EXPECT_EQ((*c1)->state, JobState::kRunning);
  EXPECT_EQ((*c1)->attempts, 1);
  EXPECT_EQ((*c1)->started_ns, 20);
  EXPECT_EQ((*c1)->output_dir, "/out/s1");
  auto c2 = db->ClaimNextJob(21);
  ASSERT_TRUE(c2.ok() && c2->has_value());
  EXPECT_EQ((*c2)->scan_id, "s2");
  auto none = db->ClaimNextJob(22);
  ASSERT_TRUE(none.ok());
  EXPECT_FALSE(none->has_value());

  ASSERT_TRUE(db->SetExternalJobId((*c1)->id, "remote-42").ok());
  ASSERT_TRUE(db->FinishJob((*c1)->id, true, "", 30).ok());
  EXPECT_FALSE(db->FinishJob((*c1)->id, true, "", 31).ok());  // not running any more
  auto done = db->JobOf("s1");
  EXPECT_EQ((*done)->state, JobState::kDone);
  EXPECT_EQ((*done)->external_id, "remote-42");
  EXPECT_EQ((*done)->finished_ns, 30);
  EXPECT_EQ(*db->PendingJobCount(), 1);
}

TEST(History, FailedJobsRetryUntilMaxAttempts) {
  const fs::path path = testing::TempDir("history-retry") / "history.sqlite";
  HistoryOptions o;
  o.max_job_attempts = 2;
  auto db = OpenDb(path, o);
  ASSERT_TRUE(db);
  ASSERT_TRUE(db->RecordScan(Record("s1", 1000)).ok());
  ASSERT_TRUE(db->EnqueueJob("s1", "local", "/out", 1).ok());
  auto a = db->ClaimNextJob(2);
  ASSERT_TRUE(db->FinishJob((*a)->id, false, "map exited 1", 3).ok());
  EXPECT_EQ((*db->JobOf("s1"))->state, JobState::kPending);
  auto b = db->ClaimNextJob(4);
  ASSERT_TRUE(b.ok() && b->has_value());
  EXPECT_EQ((*b)->attempts, 2);
  ASSERT_TRUE(db->FinishJob((*b)->id, false, "map exited 1 again", 5).ok());
  auto j = db->JobOf("s1");
  EXPECT_EQ((*j)->state, JobState::kFailed);
  EXPECT_EQ((*j)->error, "map exited 1 again");
  EXPECT_FALSE(db->ClaimNextJob(6)->has_value());
}

TEST(History, ARunningJobOfACrashedDaemonGoesBackToPending) {
  const fs::path path = testing::TempDir("history-crash") / "history.sqlite";
  {
    auto db = OpenDb(path);
    ASSERT_TRUE(db->RecordScan(Record("s1", 1000)).ok());
    ASSERT_TRUE(db->RecordScan(Record("s2", 1001)).ok());
    ASSERT_TRUE(db->EnqueueJob("s1", "local", "/out", 1).ok());
    ASSERT_TRUE(db->EnqueueJob("s2", "local", "/out", 1).ok());
    auto claimed = db->ClaimNextJob(2);
    ASSERT_TRUE(claimed->has_value());
    ASSERT_TRUE(db->FinishJob((*claimed)->id, true, "", 3).ok());
    ASSERT_TRUE(db->ClaimNextJob(4)->has_value());  // s2 running when the daemon "dies"
  }
  {
    // A second handle without recovery (the CLI) must leave the running job alone.
    auto reader = OpenDb(path);
    EXPECT_EQ(reader->recovered_jobs(), 0);
    EXPECT_EQ((*reader->JobOf("s2"))->state, JobState::kRunning);
  }
  HistoryOptions o;
  o.recover_running_jobs = true;
  auto db = OpenDb(path, o);
  ASSERT_TRUE(db);
  EXPECT_EQ(db->recovered_jobs(), 1);
  auto again = db->ClaimNextJob(10);
  ASSERT_TRUE(again.ok() && again->has_value());
  EXPECT_EQ((*again)->scan_id, "s2");
  EXPECT_EQ((*again)->attempts, 2);
  EXPECT_EQ((*db->JobOf("s1"))->state, JobState::kDone);  // a done job is never handed out again
}

TEST(History, ConcurrentClaimsFromTwoConnectionsNeverShareAJob) {
  const fs::path path = testing::TempDir("history-race") / "history.sqlite";
  {
    auto db = OpenDb(path);
    for (int i = 0; i < 40; ++i) {
      const std::string id = "s" + std::to_string(i);
      ASSERT_TRUE(db->RecordScan(Record(id, 1000 + i)).ok());
      ASSERT_TRUE(db->EnqueueJob(id, "local", "/out", i).ok());
    }
  }
  std::vector<int64_t> got[2];
  std::string failure[2];
  std::atomic<int> opened{0};
  std::atomic<size_t> claims[2] = {0, 0};
  std::atomic<bool> done[2] = {false, false};
  std::thread workers[2];
  for (int w = 0; w < 2; ++w) {
    workers[w] = std::thread([&, w] {
      auto db = HistoryDb::Open(path);
      ++opened;  // counted even on failure, so the other worker never waits forever
      struct Done {
        std::atomic<bool>& flag;
        ~Done() { flag = true; }
      } mark{done[w]};
      if (!db.ok()) {
        failure[w] = "open: " + db.error().message;
        return;
      }
      while (opened < 2) std::this_thread::yield();  // both claim at once
      for (;;) {
        auto job = (*db)->ClaimNextJob(100);
        if (!job.ok()) {
          failure[w] = "claim: " + job.error().message;
          return;
        }
        if (!job->has_value()) return;
        got[w].push_back((*job)->id);
        // Neither runs ahead by more than a claim: their transactions overlap
        // all along, and both must get jobs (no lock is held while waiting).
        ++claims[w];
        while (!done[1 - w] && claims[1 - w] + 1 < claims[w]) std::this_thread::yield();
      }
    });
  }
  for (auto& t : workers) t.join();
  for (int w = 0; w < 2; ++w) EXPECT_EQ(failure[w], "") << "worker " << w;
  // Both raced for the queue: a test where one worker drained it alone shows nothing.
  EXPECT_GT(got[0].size(), 0u);
  EXPECT_GT(got[1].size(), 0u);
  std::set<int64_t> all(got[0].begin(), got[0].end());
  all.insert(got[1].begin(), got[1].end());
  EXPECT_EQ(got[0].size() + got[1].size(), 40u);
  EXPECT_EQ(all.size(), 40u);
}

TEST(History, RetentionSeesSizesAndPendingJobs) {
  const fs::path path = testing::TempDir("history-retention") / "history.sqlite";
  auto db = OpenDb(path);
  ASSERT_TRUE(db);
  ASSERT_TRUE(db->RecordScan(Record("old", 1000)).ok());
  ASSERT_TRUE(db->RecordScan(Record("mid", 2000)).ok());
  ASSERT_TRUE(db->RecordScan(Record("new", 3000)).ok());
  ASSERT_TRUE(db->EnqueueJob("mid", "local", "/out", 1).ok());
  auto c = db->RetentionCandidates();
  ASSERT_TRUE(c.ok());
  ASSERT_EQ(c->size(), 3u);
  EXPECT_EQ((*c)[0].scan_id, "old");
  EXPECT_FALSE((*c)[0].job_pending);
  EXPECT_TRUE((*c)[1].job_pending);
  EXPECT_EQ((*c)[2].spool_bytes, 3'000'000);
  ASSERT_TRUE(db->MarkSpoolRemoved("old").ok());
  EXPECT_EQ(db->RetentionCandidates()->size(), 2u);
  EXPECT_FALSE(db->MarkSpoolRemoved("nope").ok());

  const fs::path dir = testing::TempDir("history-bytes");
  fs::create_directories(dir / "frames");
  std::ofstream(dir / "frames" / "a.png") << std::string(1234, 'x');
  std::ofstream(dir / "scan.json") << std::string(66, 'y');
  auto bytes = DirectoryBytes(dir);
  ASSERT_TRUE(bytes.ok());
  EXPECT_EQ(*bytes, 1300);
  EXPECT_FALSE(DirectoryBytes(dir / "missing").ok());
}

TEST(History, BadFilesAreErrorsThatNameThem) {
  const fs::path dir = testing::TempDir("history-bad");
  const fs::path junk = dir / "junk.sqlite";
  std::ofstream(junk) << "this is not a database, just text that is long enough to have a header............";
  auto a = HistoryDb::Open(junk);
  ASSERT_FALSE(a.ok());
  EXPECT_NE(a.error().message.find(junk.string()), std::string::npos) << a.error().message;

  HistoryOptions ro;
  ro.read_only = true;
  auto b = HistoryDb::Open(dir / "absent.sqlite", ro);
  ASSERT_FALSE(b.ok());
  EXPECT_NE(b.error().message.find("no history database"), std::string::npos);
  EXPECT_FALSE(fs::exists(dir / "absent.sqlite"));  // read-only never creates

  // Newer schema than this build: refused, untouched.
  const fs::path newer = dir / "newer.sqlite";
  sqlite3* raw = nullptr;
  ASSERT_EQ(sqlite3_open(newer.c_str(), &raw), SQLITE_OK);
  sqlite3_exec(raw, "PRAGMA user_version = 99", nullptr, nullptr, nullptr);
  sqlite3_close(raw);
  auto c = HistoryDb::Open(newer);
  ASSERT_FALSE(c.ok());
  EXPECT_NE(c.error().message.find("schema version 99 is newer"), std::string::npos) << c.error().message;

  // Someone else's database: not taken over.
  const fs::path other = dir / "other.sqlite";
  ASSERT_EQ(sqlite3_open(other.c_str(), &raw), SQLITE_OK);
  sqlite3_exec(raw, "CREATE TABLE t (x)", nullptr, nullptr, nullptr);
  sqlite3_close(raw);
  EXPECT_FALSE(HistoryDb::Open(other).ok());

  HistoryOptions bad;
  bad.read_only = true;
  bad.recover_running_jobs = true;
  std::string why;
  EXPECT_FALSE(bad.IsValid(&why));
}

TEST(History, ReadOnlyReaderSeesWritesOfAnOpenWriter) {
  const fs::path path = testing::TempDir("history-wal") / "history.sqlite";
  auto writer = OpenDb(path);
  ASSERT_TRUE(writer);
  HistoryOptions ro;
  ro.read_only = true;
  auto reader = OpenDb(path, ro);
  ASSERT_TRUE(reader);
  ASSERT_TRUE(writer->RecordScan(Record("s1", 1000)).ok());
  EXPECT_EQ(reader->Scans()->size(), 1u);
  EXPECT_FALSE(reader->RecordScan(Record("s2", 1001)).ok());  // read-only
}

// A version-1 history as PR #4's daemon wrote it (its schema verbatim), with
// a scan and a pending job: the Slurm backend's daemon migrates it in place,
// and a read-only handle (the CLI) reads it as it is, before and after.
constexpr const char* kVersion1Schema = R"sql(
CREATE TABLE scans (
  scan_id TEXT PRIMARY KEY NOT NULL,
  robot TEXT NOT NULL,
  side TEXT NOT NULL,
  start_ns INTEGER NOT NULL,
  end_ns INTEGER NOT NULL,
  outcome TEXT NOT NULL CHECK (outcome IN ('complete', 'interrupted', 'failed')),
  frames INTEGER NOT NULL,
  spool_dir TEXT NOT NULL,
  spool_bytes INTEGER NOT NULL,
  has_summary INTEGER NOT NULL,
  pairs INTEGER, successes INTEGER, success_ratio REAL,
  visible_pairs INTEGER, success_ratio_visible REAL, criterion_ratio REAL,
  correction_x_median_px REAL, correction_y_median_px REAL,
  correction_norm_median_px REAL, correction_norm_p95_px REAL,
  drift_forward_x_px REAL, drift_forward_y_px REAL, drift_reverse_x_px REAL, drift_reverse_y_px REAL,
  affine_deviation_median REAL, rotation_median_rad REAL, scale_deviation_median REAL, shear_median REAL,
  mean_occlusion REAL, pixel_size_um REAL,
  summary_json TEXT,
  health TEXT NOT NULL,
  worst_health TEXT NOT NULL
);
CREATE INDEX scans_by_end ON scans (end_ns);
CREATE TABLE scan_rows (
  scan_id TEXT NOT NULL REFERENCES scans (scan_id) ON DELETE CASCADE,
  row INTEGER NOT NULL,
  direction INTEGER NOT NULL,
  frames INTEGER NOT NULL,
  pairs INTEGER NOT NULL,
  success_ratio REAL NOT NULL,
  mean_correction_x_px REAL NOT NULL,
  mean_correction_y_px REAL NOT NULL,
  PRIMARY KEY (scan_id, row)
);
CREATE TABLE mapping_jobs (
  id INTEGER PRIMARY KEY AUTOINCREMENT,
  scan_id TEXT NOT NULL UNIQUE REFERENCES scans (scan_id),
  state TEXT NOT NULL CHECK (state IN ('pending', 'running', 'done', 'failed')),
  attempts INTEGER NOT NULL DEFAULT 0,
  created_ns INTEGER NOT NULL,
  started_ns INTEGER NOT NULL DEFAULT 0,
  finished_ns INTEGER NOT NULL DEFAULT 0,
  backend TEXT NOT NULL,
  external_id TEXT NOT NULL DEFAULT '',
  output_dir TEXT NOT NULL,
  error TEXT NOT NULL DEFAULT ''
);
CREATE INDEX mapping_jobs_by_state ON mapping_jobs (state, id);
)sql";

TEST(History, AVersion1FileKeepsItsJobsAndMigratesToVersion2) {
  const fs::path path = testing::TempDir("history-v1") / "history.sqlite";
  sqlite3* raw = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &raw), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(raw, kVersion1Schema, nullptr, nullptr, nullptr), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(raw,
                         "INSERT INTO scans (scan_id, robot, side, start_ns, end_ns, outcome, frames, spool_dir, "
                         "spool_bytes, has_summary, health, worst_health) VALUES ('old', 'r1', 'A', 1, 2, 'complete', "
                         "24, '/spool/old', 10, 0, '', '');"
                         "INSERT INTO mapping_jobs (scan_id, state, attempts, created_ns, backend, external_id, "
                         "output_dir) VALUES ('old', 'pending', 1, 5, 'local', '', '/maps/old');"
                         "PRAGMA user_version = 1;",
                         nullptr, nullptr, nullptr),
            SQLITE_OK);
  sqlite3_close(raw);

  {
    HistoryOptions ro;
    ro.read_only = true;
    auto db = OpenDb(path, ro);
    ASSERT_TRUE(db);
    auto job = db->JobOf("old");
    ASSERT_TRUE(job.ok() && *job) << (job.ok() ? "no job" : job.error().message);
    EXPECT_EQ((*job)->attempts, 1);
    EXPECT_EQ((*job)->not_before_ns, 0);
    auto subs = db->SubmissionsOf((*job)->id);
    ASSERT_TRUE(subs.ok());
    EXPECT_TRUE(subs->empty());
  }
  auto db = OpenDb(path);  // migrates
  ASSERT_TRUE(db);
  auto job = db->JobOf("old");
  ASSERT_TRUE(job.ok() && *job);
  EXPECT_EQ((*job)->state, JobState::kPending);
  EXPECT_EQ((*job)->output_dir, "/maps/old");
  EXPECT_EQ((*job)->submit_failures, 0);
  EXPECT_EQ(*db->IntegrityCheck(), "ok");
  ASSERT_EQ(sqlite3_open(path.c_str(), &raw), SQLITE_OK);
  sqlite3_stmt* st = nullptr;
  sqlite3_prepare_v2(raw, "PRAGMA user_version", -1, &st, nullptr);
  sqlite3_step(st);
  EXPECT_EQ(sqlite3_column_int(st, 0), 2);
  sqlite3_finalize(st);
  sqlite3_close(raw);

  // The version-2 queue: a failed submission defers the job without an attempt.
  auto claimed = db->ClaimNextJob(10 * kSecond);
  ASSERT_TRUE(claimed.ok() && *claimed);
  EXPECT_EQ((*claimed)->attempts, 2);
  ASSERT_TRUE(db->DeferJob((*claimed)->id, "sbatch: unable to contact slurm controller", 20 * kSecond).ok());
  EXPECT_FALSE(db->DeferJob((*claimed)->id, "again", 20 * kSecond).ok());  // no longer running
  auto early = db->ClaimNextJob(15 * kSecond);
  ASSERT_TRUE(early.ok());
  EXPECT_FALSE(*early);  // not before its retry time
  EXPECT_EQ(*db->PendingJobCount(), 1);  // still queued
  auto later = db->ClaimNextJob(21 * kSecond);
  ASSERT_TRUE(later.ok() && *later);
  EXPECT_EQ((*later)->attempts, 2);  // the deferred try did not count
  EXPECT_EQ((*later)->submit_failures, 1);
  EXPECT_EQ((*later)->error, "sbatch: unable to contact slurm controller");

  ASSERT_TRUE(db->RecordSubmission((*later)->id, {22 * kSecond, "41", "42", 4}).ok());
  ASSERT_TRUE(db->RecordSubmission((*later)->id, {30 * kSecond, "", "57", 0}).ok());
  ASSERT_TRUE(db->SetExternalState((*later)->id, "running: chunks 2/4 done").ok());
  auto subs = db->SubmissionsOf((*later)->id);
  ASSERT_TRUE(subs.ok());
  ASSERT_EQ(subs->size(), 2u);
  EXPECT_EQ((*subs)[0].array_id, "41");
  EXPECT_EQ((*subs)[0].chunks, 4);
  EXPECT_EQ((*subs)[1].merge_id, "57");
  job = db->JobOf("old");
  EXPECT_EQ((*job)->external_id, "array -, merge 57");
  EXPECT_EQ((*job)->external_state, "running: chunks 2/4 done");
  EXPECT_EQ((*job)->submit_failures, 0);
}

}  // namespace
}  // namespace combwatch
