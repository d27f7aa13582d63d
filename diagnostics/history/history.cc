#include "diagnostics/history/history.h"

#include <sqlite3.h>

#include <cmath>
#include <system_error>
#include <utility>

namespace combwatch {
namespace fs = std::filesystem;

namespace {

// Schema version 1. Figures the trend table and retention need are columns;
// the whole summary is kept as JSON next to them (ToJson(diagnosis)["summary"]).
constexpr const char* kSchemaV1 = R"sql(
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

// Version 2 (the Slurm backend): a submission that failed (controller
// unreachable) puts its job back to pending until not_before_ns without
// spending an attempt; every sbatch submission's job ids are kept; the
// backend's last polled state is shown next to the job. Additive only, so a
// version-1 file migrates in place and keeps every row.
constexpr const char* kSchemaV2 = R"sql(
ALTER TABLE mapping_jobs ADD COLUMN not_before_ns INTEGER NOT NULL DEFAULT 0;
ALTER TABLE mapping_jobs ADD COLUMN submit_failures INTEGER NOT NULL DEFAULT 0;
ALTER TABLE mapping_jobs ADD COLUMN external_state TEXT NOT NULL DEFAULT '';
CREATE TABLE mapping_job_submissions (
  id INTEGER PRIMARY KEY AUTOINCREMENT,
  job_id INTEGER NOT NULL REFERENCES mapping_jobs (id) ON DELETE CASCADE,
  submitted_ns INTEGER NOT NULL,
  array_id TEXT NOT NULL,
  merge_id TEXT NOT NULL,
  chunks INTEGER NOT NULL
);
CREATE INDEX mapping_job_submissions_by_job ON mapping_job_submissions (job_id, id);
)sql";

// One prepared statement; finalised on scope exit.
class Stmt {
 public:
  Stmt(sqlite3* db, const char* sql) { rc_ = sqlite3_prepare_v2(db, sql, -1, &stmt_, nullptr); }
  ~Stmt() { sqlite3_finalize(stmt_); }
  Stmt(const Stmt&) = delete;
  Stmt& operator=(const Stmt&) = delete;
  bool ok() const { return rc_ == SQLITE_OK; }
  Stmt& Bind(int i, int64_t v) { Check(sqlite3_bind_int64(stmt_, i, v)); return *this; }
  Stmt& Bind(int i, int v) { return Bind(i, int64_t(v)); }
  Stmt& Bind(int i, size_t v) { return Bind(i, int64_t(v)); }
  Stmt& Bind(int i, double v) { Check(sqlite3_bind_double(stmt_, i, v)); return *this; }
  Stmt& Bind(int i, const std::string& v) {
    Check(sqlite3_bind_text(stmt_, i, v.data(), int(v.size()), SQLITE_TRANSIENT));
    return *this;
  }
  // Ready for another set of bindings (after a successful step).
  void Reset() {
    sqlite3_reset(stmt_);
    sqlite3_clear_bindings(stmt_);
    if (rc_ == SQLITE_ROW || rc_ == SQLITE_DONE) rc_ = SQLITE_OK;
  }
  Stmt& BindNull(int i) { Check(sqlite3_bind_null(stmt_, i)); return *this; }
  // SQLITE_ROW: true; SQLITE_DONE: false; anything else sets the error code.
  bool Step() {
    if (rc_ != SQLITE_OK && rc_ != SQLITE_ROW && rc_ != SQLITE_DONE) return false;
    rc_ = sqlite3_step(stmt_);
    return rc_ == SQLITE_ROW;
  }
  bool failed() const { return rc_ != SQLITE_OK && rc_ != SQLITE_ROW && rc_ != SQLITE_DONE; }
  int64_t Int(int c) const { return sqlite3_column_int64(stmt_, c); }
  double Real(int c) const { return sqlite3_column_double(stmt_, c); }
  bool IsNull(int c) const { return sqlite3_column_type(stmt_, c) == SQLITE_NULL; }
  std::string Text(int c) const {
    const unsigned char* t = sqlite3_column_text(stmt_, c);
    return t ? std::string(reinterpret_cast<const char*>(t), size_t(sqlite3_column_bytes(stmt_, c))) : "";
  }

 private:
  void Check(int rc) {
    if (rc != SQLITE_OK && rc_ == SQLITE_OK) rc_ = rc;
  }
  sqlite3_stmt* stmt_ = nullptr;
  int rc_ = SQLITE_OK;
};

// Rolls back unless committed.
class Transaction {
 public:
  explicit Transaction(sqlite3* db) : db_(db) {}
  ~Transaction() {
    if (open_) sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
  }
  int Begin(bool immediate) {
    const int rc = sqlite3_exec(db_, immediate ? "BEGIN IMMEDIATE" : "BEGIN", nullptr, nullptr, nullptr);
    open_ = rc == SQLITE_OK;
    return rc;
  }
  int Commit() {
    const int rc = sqlite3_exec(db_, "COMMIT", nullptr, nullptr, nullptr);
    if (rc == SQLITE_OK) open_ = false;
    return rc;
  }

 private:
  sqlite3* db_;
  bool open_ = false;
};

JobState ParseJobState(const std::string& s) { return EnumFromName<JobState>(s).value_or(JobState::kPending); }

// A read-only handle on a version-1 file (an old daemon still runs) reads
// the version-2 columns as their defaults.
std::string JobColumns(int64_t schema_version) {
  return std::string("id, scan_id, state, attempts, created_ns, started_ns, finished_ns, backend, external_id, "
                     "output_dir, error, ") +
         (schema_version >= 2 ? "not_before_ns, submit_failures, external_state" : "0, 0, ''");
}

MappingJob JobFrom(const Stmt& s) {
  MappingJob j;
  j.id = s.Int(0);
  j.scan_id = s.Text(1);
  j.state = ParseJobState(s.Text(2));
  j.attempts = int(s.Int(3));
  j.created_ns = s.Int(4);
  j.started_ns = s.Int(5);
  j.finished_ns = s.Int(6);
  j.backend = s.Text(7);
  j.external_id = s.Text(8);
  j.output_dir = s.Text(9);
  j.error = s.Text(10);
  j.not_before_ns = s.Int(11);
  j.submit_failures = int(s.Int(12));
  j.external_state = s.Text(13);
  return j;
}

constexpr const char* kScanColumns =
    "scan_id, robot, side, start_ns, end_ns, outcome, frames, spool_dir, spool_bytes, has_summary, summary_json, "
    "health, worst_health";

}  // namespace

bool HistoryOptions::IsValid(std::string* error) const {
  if (busy_timeout_ms < 0 || busy_timeout_ms > 600000) { *error = "busy_timeout_ms must be in 0..600000"; return false; }
  if (max_job_attempts < 1 || max_job_attempts > 100) { *error = "max_job_attempts must be in 1..100"; return false; }
  if (read_only && recover_running_jobs) { *error = "a read-only history cannot recover jobs"; return false; }
  return true;
}

HistoryDb::HistoryDb(sqlite3* db, fs::path path, HistoryOptions options)
    : db_(db), path_(std::move(path)), options_(std::move(options)) {}

HistoryDb::~HistoryDb() { sqlite3_close_v2(db_); }

Error HistoryDb::Fail(const std::string& what) const {
  return Error{path_.string() + ": " + what + ": " + sqlite3_errmsg(db_)};
}

Status HistoryDb::Exec(const std::string& sql) {
  char* message = nullptr;
  if (sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, &message) != SQLITE_OK) {
    Error e{path_.string() + ": " + (message ? message : "SQLite error")};
    sqlite3_free(message);
    return e;
  }
  return Status::Ok();
}

Result<std::unique_ptr<HistoryDb>> HistoryDb::Open(const fs::path& path, const HistoryOptions& options) {
  std::string why;
  if (!options.IsValid(&why)) return Error{"history options: " + why};
  if (options.read_only) {
    std::error_code ec;
    if (!fs::exists(path, ec)) return Error{path.string() + ": no history database there"};
  }
  sqlite3* raw = nullptr;
  const int flags = options.read_only ? SQLITE_OPEN_READONLY : (SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE);
  const int rc = sqlite3_open_v2(path.c_str(), &raw, flags | SQLITE_OPEN_NOMUTEX, nullptr);
  std::unique_ptr<HistoryDb> db(new HistoryDb(raw, path, options));
  if (rc != SQLITE_OK) {
    if (!raw) return Error{path.string() + ": cannot open: out of memory"};
    return db->Fail("cannot open");
  }
  sqlite3_extended_result_codes(raw, 1);
  sqlite3_busy_timeout(raw, options.busy_timeout_ms);
  Status st = db->Exec("PRAGMA foreign_keys = ON");
  if (!st.ok()) return st.error();
  if (!options.read_only) {
    // WAL: readers (the CLI) never block the daemon's writes. FULL: a committed
    // job survives a power cut.
    Stmt wal(raw, "PRAGMA journal_mode = WAL");
    if (!wal.ok() || !wal.Step()) return db->Fail("cannot read the file as SQLite (journal_mode)");
    if (wal.Text(0) != "wal") return Error{path.string() + ": cannot switch to WAL (journal_mode " + wal.Text(0) + ")"};
    st = db->Exec("PRAGMA synchronous = FULL");
    if (!st.ok()) return st.error();
  }
  st = db->Migrate();
  if (!st.ok()) return st.error();
  if (options.recover_running_jobs) {
    Stmt recover(raw, "UPDATE mapping_jobs SET state = 'pending', started_ns = 0 WHERE state = 'running'");
    recover.Step();
    if (recover.failed()) return db->Fail("recovering running jobs");
    db->recovered_jobs_ = sqlite3_changes(raw);
  }
  return db;
}

Status HistoryDb::Migrate() {
  Stmt version(db_, "PRAGMA user_version");
  if (!version.ok() || !version.Step()) return Fail("not a readable SQLite database");
  const int64_t v = version.Int(0);
  if (v > kHistorySchemaVersion) {
    return Error{path_.string() + ": history schema version " + std::to_string(v) + " is newer than this build's " +
                 std::to_string(kHistorySchemaVersion) + "; refusing to touch it"};
  }
  schema_version_ = v;
  if (v == kHistorySchemaVersion) return Status::Ok();
  if (options_.read_only && v >= 1) return Status::Ok();  // read as it is (JobColumns); the daemon migrates it
  if (options_.read_only) {
    return Error{path_.string() + ": history schema version " + std::to_string(v) +
                 " (not a combwatch history, or one this read-only open cannot migrate)"};
  }
  if (v == 0) {
    Stmt tables(db_, "SELECT count(*) FROM sqlite_master WHERE type = 'table'");
    if (!tables.ok() || !tables.Step()) return Fail("reading the schema");
    if (tables.Int(0) != 0) {
      return Error{path_.string() + ": has tables but no combwatch schema version (user_version 0); not a history"};
    }
    Transaction tx(db_);
    if (tx.Begin(true) != SQLITE_OK) return Fail("begin");
    Status st = Exec(kSchemaV1);
    if (!st.ok()) return st;
    st = Exec("PRAGMA user_version = " + std::to_string(kHistorySchemaVersion));
    if (!st.ok()) return st;
    if (tx.Commit() != SQLITE_OK) return Fail("creating the schema");
    schema_version_ = 1;
  }
  if (schema_version_ == 1) {
    // One transaction: a crash mid-migration leaves the version-1 file as it was.
    Transaction tx(db_);
    if (tx.Begin(true) != SQLITE_OK) return Fail("begin");
    Status st = Exec(kSchemaV2);
    if (!st.ok()) return st;
    st = Exec("PRAGMA user_version = 2");
    if (!st.ok()) return st;
    if (tx.Commit() != SQLITE_OK) return Fail("migrating the schema to version 2");
    schema_version_ = 2;
  }
  return Status::Ok();
}

Status HistoryDb::RecordScan(const ScanRecord& in, const Diagnosis* diagnosis, const JobRequest* job) {
  if (in.scan_id.empty()) return Error{path_.string() + ": a scan needs a scan_id"};
  ScanRecord r = in;
  if (diagnosis) {
    r.has_summary = true;
    r.summary = diagnosis->summary;
  }
  std::string summary_json;
  if (r.has_summary) {
    Diagnosis only_summary;
    only_summary.summary = r.summary;
    summary_json = ToJson(only_summary)["summary"].dump();
  }
  const ScanSummary& s = r.summary;
  Transaction tx(db_);
  if (tx.Begin(true) != SQLITE_OK) return Fail("begin");
  {
    Stmt up(db_, R"sql(
INSERT INTO scans (scan_id, robot, side, start_ns, end_ns, outcome, frames, spool_dir, spool_bytes, has_summary,
  pairs, successes, success_ratio, visible_pairs, success_ratio_visible, criterion_ratio,
  correction_x_median_px, correction_y_median_px, correction_norm_median_px, correction_norm_p95_px,
  drift_forward_x_px, drift_forward_y_px, drift_reverse_x_px, drift_reverse_y_px,
  affine_deviation_median, rotation_median_rad, scale_deviation_median, shear_median,
  mean_occlusion, pixel_size_um, summary_json, health, worst_health)
VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15, ?16, ?17, ?18, ?19, ?20,
  ?21, ?22, ?23, ?24, ?25, ?26, ?27, ?28, ?29, ?30, ?31, ?32, ?33)
ON CONFLICT (scan_id) DO UPDATE SET robot = excluded.robot, side = excluded.side, start_ns = excluded.start_ns,
  end_ns = excluded.end_ns, outcome = excluded.outcome, frames = excluded.frames, spool_dir = excluded.spool_dir,
  spool_bytes = excluded.spool_bytes, has_summary = excluded.has_summary, pairs = excluded.pairs,
  successes = excluded.successes, success_ratio = excluded.success_ratio, visible_pairs = excluded.visible_pairs,
  success_ratio_visible = excluded.success_ratio_visible, criterion_ratio = excluded.criterion_ratio,
  correction_x_median_px = excluded.correction_x_median_px, correction_y_median_px = excluded.correction_y_median_px,
  correction_norm_median_px = excluded.correction_norm_median_px,
  correction_norm_p95_px = excluded.correction_norm_p95_px, drift_forward_x_px = excluded.drift_forward_x_px,
  drift_forward_y_px = excluded.drift_forward_y_px, drift_reverse_x_px = excluded.drift_reverse_x_px,
  drift_reverse_y_px = excluded.drift_reverse_y_px, affine_deviation_median = excluded.affine_deviation_median,
  rotation_median_rad = excluded.rotation_median_rad, scale_deviation_median = excluded.scale_deviation_median,
  shear_median = excluded.shear_median, mean_occlusion = excluded.mean_occlusion,
  pixel_size_um = excluded.pixel_size_um, summary_json = excluded.summary_json, health = excluded.health,
  worst_health = excluded.worst_health
)sql");
    if (!up.ok()) return Fail("preparing the scan insert");
    up.Bind(1, r.scan_id).Bind(2, r.robot).Bind(3, r.side).Bind(4, r.start_ns).Bind(5, r.end_ns);
    up.Bind(6, std::string(ScanOutcomeName(r.outcome))).Bind(7, r.frames).Bind(8, r.spool_dir).Bind(9, r.spool_bytes);
    up.Bind(10, int64_t(r.has_summary));
    if (r.has_summary) {
      up.Bind(11, s.pairs).Bind(12, s.successes).Bind(13, s.success_ratio).Bind(14, s.visible_pairs);
      // A figure that no pair measured is NULL, not 0: no successful pair
      // gives no correction, no affine pair no affine figure.
      auto figure = [&up](int i, double v) {
        if (std::isnan(v)) up.BindNull(i);
        else up.Bind(i, v);
      };
      up.Bind(15, s.success_ratio_visible).Bind(16, s.criterion_ratio);
      figure(17, s.correction_x.MedianOrNaN());
      figure(18, s.correction_y.MedianOrNaN());
      figure(19, s.correction_norm.MedianOrNaN());
      figure(20, s.correction_norm.P95OrNaN());
      up.Bind(21, s.forward.drift_px_per_step[0]).Bind(22, s.forward.drift_px_per_step[1]);
      up.Bind(23, s.reverse.drift_px_per_step[0]).Bind(24, s.reverse.drift_px_per_step[1]);
      figure(25, s.affine_deviation.MedianOrNaN());
      figure(26, s.rotation_rad.MedianOrNaN());
      figure(27, s.scale_deviation.MedianOrNaN());
      figure(28, s.shear.MedianOrNaN());
      up.Bind(29, s.mean_occlusion).Bind(30, s.pixel_size_um).Bind(31, summary_json);
    } else {
      for (int i = 11; i <= 31; ++i) up.BindNull(i);
    }
    up.Bind(32, r.health).Bind(33, r.worst_health);
    up.Step();
    if (up.failed()) return Fail("recording scan " + r.scan_id);
  }
  {
    Stmt del(db_, "DELETE FROM scan_rows WHERE scan_id = ?1");
    del.Bind(1, r.scan_id).Step();
    if (del.failed()) return Fail("replacing the rows of " + r.scan_id);
  }
  if (r.has_summary) {
    Stmt row(db_,
             "INSERT INTO scan_rows (scan_id, row, direction, frames, pairs, success_ratio, mean_correction_x_px, "
             "mean_correction_y_px) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8)");
    if (!row.ok()) return Fail("preparing the row insert");
    for (const RowSummary& rs : s.rows_detail) {
      row.Reset();
      row.Bind(1, r.scan_id).Bind(2, rs.row).Bind(3, rs.direction).Bind(4, rs.frames).Bind(5, rs.pairs);
      row.Bind(6, rs.success_ratio).Bind(7, rs.mean_correction_px[0]).Bind(8, rs.mean_correction_px[1]);
      row.Step();
      if (row.failed()) return Fail("recording row " + std::to_string(rs.row) + " of " + r.scan_id);
    }
  }
  if (job) {
    if (auto queued = InsertJob(r.scan_id, job->backend, job->output_dir, job->now_ns); !queued.ok())
      return queued.error();
  }
  if (tx.Commit() != SQLITE_OK) return Fail("committing scan " + r.scan_id);
  return Status::Ok();
}

namespace {

Result<ScanRecord> ScanFrom(const Stmt& q, const fs::path& path) {
  ScanRecord r;
  r.scan_id = q.Text(0);
  r.robot = q.Text(1);
  r.side = q.Text(2);
  r.start_ns = q.Int(3);
  r.end_ns = q.Int(4);
  if (!ParseScanOutcome(q.Text(5), &r.outcome)) {
    return Error{path.string() + ": scan " + r.scan_id + ": unknown outcome '" + q.Text(5) + "'"};
  }
  r.frames = q.Int(6);
  r.spool_dir = q.Text(7);
  r.spool_bytes = q.Int(8);
  r.has_summary = q.Int(9) != 0;
  r.health = q.Text(11);
  r.worst_health = q.Text(12);
  if (r.has_summary) {
    // The summary JSON is the one diagnostics.json carries: read it with the same reader.
    nlohmann::json summary = nlohmann::json::parse(q.Text(10), nullptr, false);
    if (summary.is_discarded()) return Error{path.string() + ": scan " + r.scan_id + ": summary_json does not parse"};
    nlohmann::json doc = {{"format", kDiagnosticsFormat}, {"pairs", nlohmann::json::array()}, {"summary", summary}};
    auto d = DiagnosisFromJson(doc);
    if (!d.ok()) return Error{path.string() + ": scan " + r.scan_id + ": " + d.error().message};
    r.summary = d->summary;
  }
  return r;
}

}  // namespace

Result<std::optional<ScanRecord>> HistoryDb::FindScan(const std::string& scan_id) {
  Stmt q(db_, (std::string("SELECT ") + kScanColumns + " FROM scans WHERE scan_id = ?1").c_str());
  if (!q.ok()) return Fail("preparing a scan query");
  q.Bind(1, scan_id);
  if (!q.Step()) {
    if (q.failed()) return Fail("reading scan " + scan_id);
    return std::optional<ScanRecord>();
  }
  auto r = ScanFrom(q, path_);
  if (!r.ok()) return r.error();
  auto rows = RowsOf(scan_id);
  if (!rows.ok()) return rows.error();
  r->summary.rows_detail = std::move(*rows);
  return std::optional<ScanRecord>(std::move(*r));
}

Result<std::vector<ScanRecord>> HistoryDb::Scans(const HistoryQuery& query) {
  // The newest `last`, then back to chronological order.
  std::string sql = std::string("SELECT * FROM (SELECT ") + kScanColumns +
                    " FROM scans WHERE (?1 = '' OR robot = ?1) AND (?2 = '' OR side = ?2)"
                    " AND end_ns BETWEEN ?4 AND ?5 AND (?6 = 0 OR (outcome = 'complete' AND has_summary = 1))"
                    " ORDER BY end_ns DESC, scan_id DESC LIMIT ?3) ORDER BY end_ns ASC, scan_id ASC";
  Stmt q(db_, sql.c_str());
  if (!q.ok()) return Fail("preparing the scan list");
  q.Bind(1, query.robot).Bind(2, query.side).Bind(3, int64_t(query.last > 0 ? query.last : -1));
  q.Bind(4, query.from_ns).Bind(5, query.to_ns).Bind(6, int64_t(query.complete_with_summary));
  std::vector<ScanRecord> out;
  while (q.Step()) {
    auto r = ScanFrom(q, path_);
    if (!r.ok()) return r.error();
    out.push_back(std::move(*r));
  }
  if (q.failed()) return Fail("listing scans");
  return out;
}

Result<std::vector<RowSummary>> HistoryDb::RowsOf(const std::string& scan_id) {
  Stmt q(db_,
         "SELECT row, direction, frames, pairs, success_ratio, mean_correction_x_px, mean_correction_y_px "
         "FROM scan_rows WHERE scan_id = ?1 ORDER BY row");
  if (!q.ok()) return Fail("preparing the row query");
  q.Bind(1, scan_id);
  std::vector<RowSummary> rows;
  while (q.Step()) {
    RowSummary r;
    r.row = int(q.Int(0));
    r.direction = int(q.Int(1));
    r.frames = size_t(q.Int(2));
    r.pairs = size_t(q.Int(3));
    r.success_ratio = q.Real(4);
    r.mean_correction_px = {q.Real(5), q.Real(6)};
    rows.push_back(r);
  }
  if (q.failed()) return Fail("reading the rows of " + scan_id);
  return rows;
}

Result<std::string> HistoryDb::SummaryJsonOf(const std::string& scan_id) {
  Stmt q(db_, "SELECT summary_json FROM scans WHERE scan_id = ?1");
  if (!q.ok()) return Fail("preparing a summary query");
  q.Bind(1, scan_id);
  if (!q.Step()) {
    if (q.failed()) return Fail("reading the summary of " + scan_id);
    return Error{path_.string() + ": no scan " + scan_id};
  }
  return q.IsNull(0) ? std::string() : q.Text(0);
}

Result<int64_t> HistoryDb::EnqueueJob(const std::string& scan_id, const std::string& backend,
                                      const std::string& output_dir, int64_t now_ns) {
  Transaction tx(db_);
  if (tx.Begin(true) != SQLITE_OK) return Fail("begin");
  auto id = InsertJob(scan_id, backend, output_dir, now_ns);
  if (!id.ok()) return id;
  if (tx.Commit() != SQLITE_OK) return Fail("committing the job of " + scan_id);
  return id;
}

Result<int64_t> HistoryDb::InsertJob(const std::string& scan_id, const std::string& backend,
                                     const std::string& output_dir, int64_t now_ns) {
  {
    Stmt exists(db_, "SELECT count(*) FROM scans WHERE scan_id = ?1");
    exists.Bind(1, scan_id);
    if (!exists.Step()) return Fail("looking up scan " + scan_id);
    if (exists.Int(0) == 0) return Error{path_.string() + ": cannot queue a job for unrecorded scan " + scan_id};
  }
  {
    Stmt existing(db_, "SELECT id FROM mapping_jobs WHERE scan_id = ?1");
    existing.Bind(1, scan_id);
    if (existing.Step()) return existing.Int(0);
    if (existing.failed()) return Fail("looking up the job of " + scan_id);
  }
  Stmt ins(db_,
           "INSERT INTO mapping_jobs (scan_id, state, created_ns, backend, output_dir) "
           "VALUES (?1, 'pending', ?2, ?3, ?4)");
  ins.Bind(1, scan_id).Bind(2, now_ns).Bind(3, backend).Bind(4, output_dir);
  ins.Step();
  if (ins.failed()) return Fail("queueing the job of " + scan_id);
  return int64_t(sqlite3_last_insert_rowid(db_));
}

Result<std::optional<MappingJob>> HistoryDb::ClaimNextJob(int64_t now_ns) {
  Transaction tx(db_);
  if (tx.Begin(true) != SQLITE_OK) return Fail("begin");
  int64_t id = 0;
  {
    Stmt claim(db_,
               "UPDATE mapping_jobs SET state = 'running', attempts = attempts + 1, started_ns = ?1, finished_ns = 0 "
               "WHERE id = (SELECT id FROM mapping_jobs WHERE state = 'pending' AND not_before_ns <= ?1 "
               "ORDER BY id LIMIT 1) RETURNING id");
    if (!claim.ok()) return Fail("preparing the claim");
    claim.Bind(1, now_ns);
    if (!claim.Step()) {
      if (claim.failed()) return Fail("claiming a job");
      return std::optional<MappingJob>();
    }
    id = claim.Int(0);
    while (claim.Step()) {
    }
    if (claim.failed()) return Fail("claiming a job");
  }
  Stmt q(db_, ("SELECT " + JobColumns(schema_version_) + " FROM mapping_jobs WHERE id = ?1").c_str());
  q.Bind(1, id);
  if (!q.Step()) return Fail("reading claimed job " + std::to_string(id));
  MappingJob job = JobFrom(q);
  if (tx.Commit() != SQLITE_OK) return Fail("committing the claim of job " + std::to_string(id));
  return std::optional<MappingJob>(job);
}

Status HistoryDb::SetExternalJobId(int64_t job_id, const std::string& external_id) {
  Stmt up(db_, "UPDATE mapping_jobs SET external_id = ?2 WHERE id = ?1");
  up.Bind(1, job_id).Bind(2, external_id).Step();
  if (up.failed()) return Fail("setting the external id of job " + std::to_string(job_id));
  if (sqlite3_changes(db_) != 1) return Error{path_.string() + ": no job " + std::to_string(job_id)};
  return Status::Ok();
}

Status HistoryDb::FinishJob(int64_t job_id, bool ok, const std::string& error, int64_t now_ns) {
  Stmt up(db_,
          "UPDATE mapping_jobs SET finished_ns = ?2, error = ?3, "
          "state = CASE WHEN ?4 THEN 'done' WHEN attempts < ?5 THEN 'pending' ELSE 'failed' END "
          "WHERE id = ?1 AND state = 'running'");
  up.Bind(1, job_id).Bind(2, now_ns).Bind(3, ok ? std::string() : error).Bind(4, int64_t(ok));
  up.Bind(5, options_.max_job_attempts).Step();
  if (up.failed()) return Fail("finishing job " + std::to_string(job_id));
  if (sqlite3_changes(db_) != 1) return Error{path_.string() + ": job " + std::to_string(job_id) + " is not running"};
  return Status::Ok();
}

Status HistoryDb::DeferJob(int64_t job_id, const std::string& error, int64_t not_before_ns) {
  Stmt up(db_,
          "UPDATE mapping_jobs SET state = 'pending', attempts = max(attempts - 1, 0), started_ns = 0, "
          "submit_failures = submit_failures + 1, not_before_ns = ?2, error = ?3 WHERE id = ?1 AND state = 'running'");
  up.Bind(1, job_id).Bind(2, not_before_ns).Bind(3, error).Step();
  if (up.failed()) return Fail("deferring job " + std::to_string(job_id));
  if (sqlite3_changes(db_) != 1) return Error{path_.string() + ": job " + std::to_string(job_id) + " is not running"};
  return Status::Ok();
}

Status HistoryDb::RecordSubmission(int64_t job_id, const JobSubmission& submission) {
  Transaction tx(db_);
  if (tx.Begin(true) != SQLITE_OK) return Fail("begin");
  {
    Stmt ins(db_,
             "INSERT INTO mapping_job_submissions (job_id, submitted_ns, array_id, merge_id, chunks) "
             "VALUES (?1, ?2, ?3, ?4, ?5)");
    ins.Bind(1, job_id).Bind(2, submission.submitted_ns).Bind(3, submission.array_id).Bind(4, submission.merge_id);
    ins.Bind(5, submission.chunks).Step();
    if (ins.failed()) return Fail("recording a submission of job " + std::to_string(job_id));
  }
  {
    const std::string external = "array " + (submission.array_id.empty() ? "-" : submission.array_id) + ", merge " +
                                 submission.merge_id;
    Stmt up(db_, "UPDATE mapping_jobs SET external_id = ?2, submit_failures = 0, not_before_ns = 0 WHERE id = ?1");
    up.Bind(1, job_id).Bind(2, external).Step();
    if (up.failed()) return Fail("recording a submission of job " + std::to_string(job_id));
    if (sqlite3_changes(db_) != 1) return Error{path_.string() + ": no job " + std::to_string(job_id)};
  }
  if (tx.Commit() != SQLITE_OK) return Fail("committing a submission of job " + std::to_string(job_id));
  return Status::Ok();
}

Result<std::vector<JobSubmission>> HistoryDb::SubmissionsOf(int64_t job_id) {
  std::vector<JobSubmission> out;
  if (schema_version_ < 2) return out;
  Stmt q(db_,
         "SELECT submitted_ns, array_id, merge_id, chunks FROM mapping_job_submissions WHERE job_id = ?1 ORDER BY id");
  q.Bind(1, job_id);
  while (q.Step()) out.push_back({q.Int(0), q.Text(1), q.Text(2), q.Int(3)});
  if (q.failed()) return Fail("listing the submissions of job " + std::to_string(job_id));
  return out;
}

Status HistoryDb::SetExternalState(int64_t job_id, const std::string& state) {
  Stmt up(db_, "UPDATE mapping_jobs SET external_state = ?2 WHERE id = ?1");
  up.Bind(1, job_id).Bind(2, state).Step();
  if (up.failed()) return Fail("setting the backend state of job " + std::to_string(job_id));
  if (sqlite3_changes(db_) != 1) return Error{path_.string() + ": no job " + std::to_string(job_id)};
  return Status::Ok();
}

Result<std::optional<MappingJob>> HistoryDb::JobOf(const std::string& scan_id) {
  Stmt q(db_, ("SELECT " + JobColumns(schema_version_) + " FROM mapping_jobs WHERE scan_id = ?1").c_str());
  q.Bind(1, scan_id);
  if (q.Step()) return std::optional<MappingJob>(JobFrom(q));
  if (q.failed()) return Fail("reading the job of " + scan_id);
  return std::optional<MappingJob>();
}

Result<std::vector<MappingJob>> HistoryDb::Jobs() {
  Stmt q(db_, ("SELECT " + JobColumns(schema_version_) + " FROM mapping_jobs ORDER BY id").c_str());
  std::vector<MappingJob> out;
  while (q.Step()) out.push_back(JobFrom(q));
  if (q.failed()) return Fail("listing jobs");
  return out;
}

Result<int64_t> HistoryDb::PendingJobCount() {
  Stmt q(db_, "SELECT count(*) FROM mapping_jobs WHERE state IN ('pending', 'running')");
  if (!q.Step()) return Fail("counting jobs");
  return q.Int(0);
}

Result<std::vector<RetentionEntry>> HistoryDb::RetentionCandidates() {
  Stmt q(db_,
         "SELECT s.scan_id, s.spool_dir, s.spool_bytes, s.end_ns, "
         "EXISTS (SELECT 1 FROM mapping_jobs j WHERE j.scan_id = s.scan_id AND j.state IN ('pending', 'running')) "
         "FROM scans s WHERE s.spool_dir != '' ORDER BY s.end_ns ASC, s.scan_id ASC");
  std::vector<RetentionEntry> out;
  while (q.Step()) {
    out.push_back({q.Text(0), q.Text(1), q.Int(2), q.Int(3), q.Int(4) != 0});
  }
  if (q.failed()) return Fail("listing spool scans");
  return out;
}

Status HistoryDb::MarkSpoolRemoved(const std::string& scan_id) {
  Stmt up(db_, "UPDATE scans SET spool_dir = '', spool_bytes = 0 WHERE scan_id = ?1");
  up.Bind(1, scan_id).Step();
  if (up.failed()) return Fail("marking the spool of " + scan_id + " removed");
  if (sqlite3_changes(db_) != 1) return Error{path_.string() + ": no scan " + scan_id};
  return Status::Ok();
}

Result<std::string> HistoryDb::IntegrityCheck() {
  Stmt q(db_, "PRAGMA integrity_check");
  if (!q.ok()) return Fail("integrity_check");
  std::string out;
  while (q.Step()) {
    if (!out.empty()) out += "; ";
    out += q.Text(0);
  }
  if (q.failed()) return Fail("integrity_check");
  return out;
}

Result<int64_t> DirectoryBytes(const fs::path& dir) {
  std::error_code ec;
  int64_t total = 0;
  fs::recursive_directory_iterator it(dir, fs::directory_options::skip_permission_denied, ec);
  if (ec) return Error{dir.string() + ": " + ec.message()};
  for (const fs::recursive_directory_iterator end; it != end; it.increment(ec)) {
    if (ec) return Error{dir.string() + ": " + ec.message()};
    if (it->is_regular_file(ec) && !ec) total += int64_t(it->file_size(ec));
    if (ec) return Error{it->path().string() + ": " + ec.message()};
  }
  return total;
}

}  // namespace combwatch
