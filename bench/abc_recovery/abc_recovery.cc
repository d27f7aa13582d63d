// Benchmark of the bee-colony recovery of lost inter-row pairs (issue 3).
//
// Builds the inter-row pairs of simulated scans (each frame with its
// `--neighbours` nearest frames by x in the next row, both directions, as the
// graph does), injects an odometry error of e cells (random direction, one per
// trial) into the true T_ij's translation, and runs from that start
//   - the plain KLT (3 levels, the core's criterion), and
//   - AbcRecover (bee colony, then the KLT from its best sources).
// Right = the accepted T_ij within 1 px of truth anywhere on the frame
// (MaxGridDisplacement over the 3x3 grid); truth is T_i^-1 T_j of the true
// poses (what truth.csv holds). Lost = the plain KLT did not pass; recovered =
// lost and AbcRecover passed. One table row per error level. Single-threaded,
// so ms/pair is the cost on one core.
//
//   abc_recovery [--preset small|hive|dense] [--rows R --cols C --width W --height H
//                 --overlap-x X --coverage C] [--sim-seeds 1,2,3] [--trials N]
//                [--errors 0.25,0.5,1,1.5,2] [--weights none|binary|distance]
//                [--population P --cycles N --abandon L --klt-starts K] [--scan DIR]
//
// --scan DIR reads a recorded scan with truth.csv instead of rendering
// (rows from the truth poses; --cell-mm gives the comb's cell pitch).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <map>
#include <memory>
#include <optional>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "core/affine.h"
#include "core/image/preprocess.h"
#include "core/registration/abc.h"
#include "core/registration/klt.h"
#include "core/registration/weights.h"
#include "core/scan/scan.h"
#include "sim/sim.h"

namespace combwatch::bench {
namespace {

// Frames with truth, from the simulator or a recorded scan.
class FrameSet {
 public:
  virtual ~FrameSet() = default;
  virtual size_t size() const = 0;
  virtual Affine2 truth(size_t k) const = 0;
  virtual int row(size_t k) const = 0;
  virtual Result<cv::Mat> Image(size_t k, cv::Mat* heatmap) const = 0;
  virtual int width() const = 0;
  virtual int height() const = 0;
  virtual double cell_px() const = 0;
  virtual std::string name() const = 0;
};

class SimFrames : public FrameSet {
 public:
  explicit SimFrames(const sim::SimOptions& o) : scan_(o), o_(o) {}
  size_t size() const override { return scan_.frame_count(); }
  Affine2 truth(size_t k) const override { return scan_.true_pose(k); }
  int row(size_t k) const override { return scan_.row_of(k); }
  Result<cv::Mat> Image(size_t k, cv::Mat* heatmap) const override { return scan_.RenderFrame(k, heatmap); }
  int width() const override { return o_.gantry.width; }
  int height() const override { return o_.gantry.height; }
  double cell_px() const override { return o_.comb.cell_mm * 1000.0 / o_.gantry.pixel_size_um; }
  std::string name() const override {
    std::ostringstream s;
    s << o_.scan_id << " seed " << o_.seed << " (" << o_.gantry.rows << "x" << o_.gantry.cols << " of "
      << o_.gantry.width << "x" << o_.gantry.height << ")";
    return s.str();
  }

 private:
  sim::SimScan scan_;
  sim::SimOptions o_;
};

class RecordedFrames : public FrameSet {
 public:
  RecordedFrames(Scan scan, double cell_mm) : scan_(std::move(scan)), cell_mm_(cell_mm) {
    // Rows: a new row where the true y jumps by more than half a frame.
    int r = 0;
    for (size_t k = 0; k < scan_.frames.size(); ++k) {
      if (k > 0 && std::abs(truth(k).ty - truth(k - 1).ty) > 0.5 * height()) ++r;
      rows_.push_back(r);
    }
  }
  size_t size() const override { return scan_.frames.size(); }
  Affine2 truth(size_t k) const override { return scan_.truth[scan_.frames[k].index]; }
  int row(size_t k) const override { return rows_[k]; }
  Result<cv::Mat> Image(size_t k, cv::Mat* heatmap) const override {
    if (heatmap && scan_.has_heatmaps) {
      auto h = LoadHeatmap(scan_, k);
      if (!h.ok()) return h.error();
      *heatmap = *h;
    }
    return LoadFrameImage(scan_, k);
  }
  int width() const override { return scan_.meta.width; }
  int height() const override { return scan_.meta.height; }
  double cell_px() const override { return cell_mm_ * 1000.0 / scan_.meta.pixel_size_um; }
  std::string name() const override { return scan_.dir.string(); }

 private:
  Scan scan_;
  double cell_mm_;
  std::vector<int> rows_;
};

struct Pair {
  size_t i, j;  // row(i) + 1 == row(j)
};

// Each frame with its n nearest frames by true x in the adjacent row (both
// directions), as (upper row, lower row) pairs without duplicates.
std::vector<Pair> InterRowPairs(const FrameSet& f, int n) {
  std::map<int, std::vector<size_t>> rows;
  for (size_t k = 0; k < f.size(); ++k) rows[f.row(k)].push_back(k);
  std::set<std::pair<size_t, size_t>> seen;
  std::vector<Pair> pairs;
  auto nearest = [&](size_t k, const std::vector<size_t>& other) {
    std::vector<size_t> c = other;
    const double x = f.truth(k).tx;
    std::stable_sort(c.begin(), c.end(), [&](size_t a, size_t b) {
      return std::abs(f.truth(a).tx - x) < std::abs(f.truth(b).tx - x);
    });
    c.resize(std::min<size_t>(c.size(), size_t(n)));
    return c;
  };
  for (const auto& [r, members] : rows) {
    auto next = rows.find(r + 1);
    if (next == rows.end()) continue;
    for (size_t i : members)
      for (size_t j : nearest(i, next->second)) seen.insert({i, j});
    for (size_t j : next->second)
      for (size_t i : nearest(j, members)) seen.insert({i, j});
  }
  for (const auto& [i, j] : seen) pairs.push_back({i, j});
  return pairs;
}

struct Row {
  double error_cells = 0;
  int pairs = 0;
  int klt_success = 0, klt_right = 0;
  int abc_success = 0, abc_right = 0, abc_ambiguous = 0;
  int lost = 0, recovered = 0, recovered_right = 0;
  int recovered_wrong_cell = 0;                  // recovered at more than a quarter cell from truth
  int lost_registrable = 0, recovered_registrable = 0, recovered_registrable_right = 0;
  double evaluations = 0, abc_ms = 0, klt_ms = 0, abc_cpu_ms = 0, klt_cpu_ms = 0;
};

double Ms(std::chrono::steady_clock::time_point a, std::chrono::steady_clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

// CPU time of this thread, ms: on a shared machine the wall clock also
// counts other people's work.
double ThreadCpuMs() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

std::vector<double> ParseList(const std::string& s) {
  std::vector<double> v;
  std::stringstream in(s);
  std::string item;
  while (std::getline(in, item, ',')) v.push_back(std::stod(item));
  return v;
}

}  // namespace
}  // namespace combwatch::bench

int main(int argc, char** argv) {
  using namespace combwatch;
  using namespace combwatch::bench;
  CLI::App app{"Bee-colony recovery of lost inter-row pairs against the plain KLT"};
  std::string preset = "small", errors_s = "0.25,0.5,1,1.5,2", seeds_s = "1,2,3", weights_s = "none";
  std::optional<int> rows, cols, width, height;
  std::optional<double> overlap_x, coverage;
  std::vector<std::string> scans;
  double cell_mm = 5.4;
  int trials = 3, neighbours = 2, verbose = 0;
  AbcOptions abc;
  app.add_option("--preset", preset, "Simulator preset: small | hive | dense")->capture_default_str();
  app.add_option("--rows", rows, "Override the preset's rows");
  app.add_option("--cols", cols, "Override the preset's frames per row");
  app.add_option("--width", width, "Override the image width");
  app.add_option("--height", height, "Override the image height");
  app.add_option("--overlap-x", overlap_x, "Override the within-row overlap");
  app.add_option("--coverage", coverage, "Override the bee coverage");
  app.add_option("--sim-seeds", seeds_s, "Simulator seeds, one scan each")->capture_default_str();
  app.add_option("--scan", scans, "Recorded scan directories with truth.csv instead of the simulator");
  app.add_option("--cell-mm", cell_mm, "Comb cell pitch of --scan scans (mm)")->capture_default_str();
  app.add_option("--errors", errors_s, "Injected odometry errors (cells)")->capture_default_str();
  app.add_option("--trials", trials, "Error directions per pair and level")->capture_default_str();
  app.add_option("--neighbours", neighbours, "Nearest frames in the adjacent row (N_i)")->capture_default_str();
  app.add_option("--weights", weights_s, "Bee weights from the heatmaps: none | binary | distance")
      ->capture_default_str();
  app.add_option("--population", abc.population)->capture_default_str();
  app.add_option("--cycles", abc.cycles)->capture_default_str();
  app.add_option("--abandon", abc.abandon_limit)->capture_default_str();
  app.add_option("--klt-starts", abc.klt_starts)->capture_default_str();
  app.add_option("-v,--verbose", verbose, "1: one line per wrong or ambiguous result, 2: every run");
  CLI11_PARSE(app, argc, argv);

  WeightOptions wo;
  if (!ParseWeightScheme(weights_s, &wo.scheme)) {
    std::fprintf(stderr, "--weights: unknown scheme '%s'\n", weights_s.c_str());
    return 2;
  }
  std::vector<double> errors, seeds;
  try {
    errors = ParseList(errors_s);
    seeds = ParseList(seeds_s);
  } catch (const std::exception&) {
    std::fprintf(stderr, "--errors/--sim-seeds: comma-separated numbers expected\n");
    return 2;
  }

  std::vector<std::unique_ptr<FrameSet>> sets;
  if (!scans.empty()) {
    for (const std::string& dir : scans) {
      auto scan = LoadScan(dir);
      if (!scan.ok()) {
        std::fprintf(stderr, "%s\n", scan.error().message.c_str());
        return 1;
      }
      if (!scan->has_truth) {
        std::fprintf(stderr, "%s: no truth.csv\n", dir.c_str());
        return 1;
      }
      sets.push_back(std::make_unique<RecordedFrames>(std::move(scan).value(), cell_mm));
    }
  } else {
    for (double seed : seeds) {
      auto p = sim::SimOptions::Preset(preset);
      if (!p.ok()) {
        std::fprintf(stderr, "%s\n", p.error().message.c_str());
        return 2;
      }
      sim::SimOptions so = *p;
      so.seed = uint64_t(seed);
      if (rows) so.gantry.rows = *rows;
      if (cols) so.gantry.cols = *cols;
      if (width) so.gantry.width = *width;
      if (height) so.gantry.height = *height;
      if (overlap_x) so.gantry.overlap_x = *overlap_x;
      if (coverage) so.bees.coverage = *coverage;
      std::string why;
      if (!so.IsValid(&why)) {
        std::fprintf(stderr, "simulator options: %s\n", why.c_str());
        return 2;
      }
      sets.push_back(std::make_unique<SimFrames>(so));
    }
  }

  KltOptions klt;
  klt.levels = 3;
  PreprocessOptions pp;
  pp.levels = 3;
  std::vector<Row> table(errors.size());
  for (size_t e = 0; e < errors.size(); ++e) table[e].error_cells = errors[e];
  int width_px = 0, height_px = 0, registrable_pairs = 0, all_pairs = 0;
  double cell_px = 0;

  for (const auto& set : sets) {
    width_px = set->width();
    height_px = set->height();
    cell_px = set->cell_px();
    abc.cell_px = cell_px;
    const std::vector<Pair> pairs = InterRowPairs(*set, neighbours);
    std::fprintf(stderr, "%s: %zu inter-row pairs, cell %.1f px\n", set->name().c_str(), pairs.size(), cell_px);
    // Frames are prepared when first needed and dropped after their last pair
    // (pairs come ordered by the upper frame), so two rows at most are held.
    std::map<size_t, size_t> last_use;
    for (size_t p = 0; p < pairs.size(); ++p) {
      last_use[pairs[p].i] = p;
      last_use[pairs[p].j] = p;
    }
    std::map<size_t, PreparedFrame> prepared;
    auto get = [&](size_t k) -> const PreparedFrame* {
      auto it = prepared.find(k);
      if (it != prepared.end()) return &it->second;
      cv::Mat heatmap;
      auto img = set->Image(k, wo.scheme == WeightScheme::kNone ? nullptr : &heatmap);
      if (!img.ok()) {
        std::fprintf(stderr, "frame %zu: %s\n", k, img.error().message.c_str());
        return nullptr;
      }
      const cv::Mat weight = heatmap.empty() ? cv::Mat() : BeeWeightFromHeatmap(heatmap, wo);
      auto f = PrepareFrame(*img, weight, pp);
      if (!f.ok()) {
        std::fprintf(stderr, "frame %zu: %s\n", k, f.error().message.c_str());
        return nullptr;
      }
      return &prepared.emplace(k, std::move(f).value()).first->second;
    };
    std::mt19937_64 rng(12345);
    for (size_t p = 0; p < pairs.size(); ++p) {
      const PreparedFrame* fi = get(pairs[p].i);
      const PreparedFrame* fj = get(pairs[p].j);
      if (!fi || !fj) return 1;
      const Affine2 truth = set->truth(pairs[p].i).Inverse() * set->truth(pairs[p].j);
      // Registrable: the plain KLT from the true translation passes and is
      // right. What no start can fix (bees over the overlap, a poorly
      // determined affine) is not the search's to recover.
      const KltResult from_truth = RegisterPair(*fi, *fj, Affine2::Translation(truth.tx, truth.ty), klt);
      const bool registrable =
          from_truth.success && MaxGridDisplacement(from_truth.T, truth, set->width(), set->height()) < 1.0;
      registrable_pairs += registrable;
      ++all_pairs;
      for (size_t e = 0; e < errors.size(); ++e) {
        for (int t = 0; t < trials; ++t) {
          const double phi = 2 * M_PI * double(rng() >> 11) * 0x1.0p-53;
          const double err = errors[e] * cell_px;
          const Affine2 start = Affine2::Translation(truth.tx + err * std::cos(phi), truth.ty + err * std::sin(phi));
          Row& row = table[e];
          ++row.pairs;
          const auto t0 = std::chrono::steady_clock::now();
          const double c0 = ThreadCpuMs();
          const KltResult plain = RegisterPair(*fi, *fj, start, klt);
          const auto t1 = std::chrono::steady_clock::now();
          const double c1 = ThreadCpuMs();
          abc.seed = rng();
          auto r = AbcRecover(*fi, *fj, start, abc, klt);
          const auto t2 = std::chrono::steady_clock::now();
          const double c2 = ThreadCpuMs();
          row.klt_cpu_ms += c1 - c0;
          row.abc_cpu_ms += c2 - c1;
          if (!r.ok()) {
            std::fprintf(stderr, "%s\n", r.error().message.c_str());
            return 1;
          }
          row.klt_ms += Ms(t0, t1);
          row.abc_ms += Ms(t1, t2);
          row.evaluations += r->evaluations;
          const bool plain_right = plain.success && MaxGridDisplacement(plain.T, truth, width_px, height_px) < 1.0;
          const double abc_err = MaxGridDisplacement(r->klt.T, truth, width_px, height_px);
          const bool abc_right = r->klt.success && abc_err < 1.0;
          row.klt_success += plain.success;
          row.klt_right += plain_right;
          row.abc_success += r->klt.success;
          row.abc_right += abc_right;
          row.abc_ambiguous += r->ambiguous;
          if (!plain.success) {
            ++row.lost;
            row.recovered += r->klt.success;
            row.recovered_right += abc_right;
            row.recovered_wrong_cell += r->klt.success && abc_err > 0.25 * cell_px;
            if (registrable) {
              ++row.lost_registrable;
              row.recovered_registrable += r->klt.success;
              row.recovered_registrable_right += abc_right;
            }
          }
          const bool wrong = (r->klt.success && !abc_right) || (plain.success && !plain_right);
          if (verbose >= 2 || (verbose >= 1 && (wrong || r->ambiguous))) {
            std::fprintf(stderr,
                         "  pair %zu-%zu err %.2f cells: klt %d (%s) | abc %d err %.2f px cost %.3f evals %d runs %d "
                         "eg %.3f pred %.2f inl %.2f chg %.2f ov %.2f %s\n",
                         pairs[p].i, pairs[p].j, errors[e], plain.success, plain.failure.c_str(), r->klt.success,
                         abc_err, r->best_cost, r->evaluations, r->klt_runs, r->klt.e_grad, r->klt.predicted_error_px, r->klt.inlier_share,
                         r->klt.changed_share, r->klt.overlap_share, r->klt.failure.c_str());
          }
        }
      }
      for (size_t k : {pairs[p].i, pairs[p].j})
        if (last_use[k] == p) prepared.erase(k);
    }
  }

  std::printf("ABC: population %d, cycles %d, abandon %d, klt_starts %d, window %.0f px (3 cells), "
              "score level 2; KLT 3 levels; weights %s\n",
              abc.population, abc.cycles, abc.abandon_limit, abc.klt_starts, 3 * cell_px, weights_s.c_str());
  std::printf("Registrable pairs (KLT from the true translation passes, within 1 px): %d of %d\n", registrable_pairs,
              all_pairs);
  std::printf("| error (cells) | pairs | KLT ok | KLT right | ABC+KLT ok | ABC+KLT right | lost by KLT | recovered "
              "| recovered/lost | wrong recovered (>1 px) | wrong cell (>1/4 cell) | ambiguous "
              "| registrable lost | recovered of those | wrong of those | evals/pair | ABC ms/pair CPU (wall) | KLT ms/pair CPU (wall) |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
  for (const Row& r : table) {
    const double n = std::max(1, r.pairs);
    const int wrong = r.recovered - r.recovered_right;
    const int reg_wrong = r.recovered_registrable - r.recovered_registrable_right;
    std::printf("| %.2f | %d | %d | %d | %d | %d | %d | %d | %.1f%% | %d (%.1f%%) | %d (%.1f%%) | %d | %d | %d (%.1f%%) "
                "| %d (%.1f%%) | %.0f | %.0f (%.0f) | %.1f (%.1f) |\n",
                r.error_cells, r.pairs, r.klt_success, r.klt_right, r.abc_success, r.abc_right, r.lost, r.recovered,
                r.lost ? 100.0 * r.recovered / r.lost : 0.0, wrong, r.recovered ? 100.0 * wrong / r.recovered : 0.0,
                r.recovered_wrong_cell, r.recovered ? 100.0 * r.recovered_wrong_cell / r.recovered : 0.0,
                r.abc_ambiguous, r.lost_registrable, r.recovered_registrable,
                r.lost_registrable ? 100.0 * r.recovered_registrable / r.lost_registrable : 0.0, reg_wrong,
                r.recovered_registrable ? 100.0 * reg_wrong / r.recovered_registrable : 0.0, r.evaluations / n,
                r.abc_cpu_ms / n, r.abc_ms / n, r.klt_cpu_ms / n, r.klt_ms / n);
  }
  return 0;
}
