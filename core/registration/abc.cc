#include "core/registration/abc.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include "core/registration/coarse_score.h"

namespace combwatch {

bool AbcOptions::IsValid(std::string* error) const {
  auto fail = [&](const char* why) {
    if (error) *error = why;
    return false;
  };
  if (population < 2 || population > 10000) return fail("population must be in 2..10000");
  if (cycles < 0 || cycles > 100000) return fail("cycles must be in 0..100000");
  if (abandon_limit < 1) return fail("abandon_limit must be >= 1");
  if (!(window_px >= 0) || !std::isfinite(window_px)) return fail("window_px must be >= 0 and finite");
  if (!(cell_px >= 0) || !std::isfinite(cell_px)) return fail("cell_px must be >= 0 and finite");
  if (window_px == 0 && cell_px == 0) return fail("cell_px must be > 0 when window_px is 0 (window = 3 cells)");
  if (!(max_rotation_rad >= 0 && max_rotation_rad <= 0.5)) return fail("max_rotation_rad must be in [0, 0.5]");
  if (score_level < -1 || score_level > 7) return fail("score_level must be -1 (coarsest) or in 0..7");
  if (!(score_smooth_px >= 0 && score_smooth_px <= 20)) return fail("score_smooth_px must be in [0, 20]");
  if (!(min_overlap_share >= 0 && min_overlap_share < 1)) return fail("min_overlap_share must be in [0, 1)");
  if (klt_starts < 1 || klt_starts > 64) return fail("klt_starts must be in 1..64");
  if (!(distinct_px >= 0) || !std::isfinite(distinct_px)) return fail("distinct_px must be >= 0 and finite");
  if (!(agree_px > 0) || !std::isfinite(agree_px)) return fail("agree_px must be > 0 and finite");
  return true;
}

namespace {

// SplitMix64: a small generator whose output is the same on every platform
// and standard library (std::uniform_real_distribution is not).
class Random {
 public:
  explicit Random(uint64_t seed) : state_(seed) {}
  uint64_t Next() {
    uint64_t z = (state_ += 0x9e3779b97f4a7c15ull);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    return z ^ (z >> 31);
  }
  double Uniform() { return double(Next() >> 11) * 0x1.0p-53; }  // [0, 1)
  double Symmetric() { return 2.0 * Uniform() - 1.0; }          // [-1, 1)
  int Below(int n) { return int(Uniform() * n); }                // 0..n-1

 private:
  uint64_t state_;
};

// A food source in normalised coordinates: p in [-1, 1]^3 maps to
// [tx, ty, theta] = start + (p0 W, p1 W, p2 R).
using Params = std::array<double, 3>;

struct Source {
  Params p{};
  double cost = 1.0;
  int trials = 0;
};

struct Scored {
  Params p{};
  double cost = 1.0;
};

class Colony {
 public:
  Colony(const CoarseGradientScorer& scorer, const Affine2& start, double window_px, double rotation_rad,
         int width, int height)
      : scorer_(scorer), start_(start), window_px_(window_px), rotation_rad_(rotation_rad),
        cx_(0.5 * (width - 1)), cy_(0.5 * (height - 1)) {}

  // T_ij of a source: the start's linear part, then a rotation by theta
  // about frame j's centre, then the translation offset.
  Affine2 Transform(const Params& p) const {
    const double th = p[2] * rotation_rad_, ct = std::cos(th), st = std::sin(th);
    const Affine2 rot = Affine2::Translation(cx_, cy_) * Affine2{ct, -st, 0, st, ct, 0} *
                        Affine2::Translation(-cx_, -cy_);
    return Affine2::Translation(p[0] * window_px_, p[1] * window_px_) * start_ * rot;
  }

  double Evaluate(const Params& p) {
    const double cost = scorer_.Score(Transform(p)).e_grad;
    archive_.push_back({p, cost});
    return cost;
  }

  const std::vector<Scored>& archive() const { return archive_; }

 private:
  const CoarseGradientScorer& scorer_;
  Affine2 start_;
  double window_px_, rotation_rad_, cx_, cy_;
  std::vector<Scored> archive_;
};

// ABC fitness for a cost in [0, 1]: higher is better. Karaboga's 1 / (1 + f)
// spans only [0.5, 1] for these costs, too flat for the onlookers to prefer
// anything, so the costs of the current population are stretched to [0, 1]
// first (plus a floor so every source keeps a chance).
std::vector<double> SelectionWeights(const std::vector<Source>& sources) {
  double lo = 1e9, hi = -1e9;
  for (const Source& s : sources) {
    lo = std::min(lo, s.cost);
    hi = std::max(hi, s.cost);
  }
  std::vector<double> w(sources.size());
  const double span = hi - lo;
  for (size_t k = 0; k < sources.size(); ++k) {
    w[k] = 0.1 + (span > 1e-12 ? (hi - sources[k].cost) / span : 1.0);
  }
  return w;
}

}  // namespace

Result<AbcResult> AbcRecover(const PreparedFrame& fi, const PreparedFrame& fj, const Affine2& start,
                             const AbcOptions& abc, const KltOptions& klt) {
  std::string why;
  if (!abc.IsValid(&why)) return Error{"invalid bee colony options: " + why};
  if (!klt.IsValid(&why)) return Error{"invalid KLT options: " + why};
  const int available = int(std::min(fi.levels.size(), fj.levels.size()));
  if (available < klt.levels) {
    return Error{"frames prepared with " + std::to_string(available) + " pyramid levels, the KLT uses " +
                 std::to_string(klt.levels)};
  }
  const int level = abc.score_level < 0 ? available - 1 : abc.score_level;
  if (level >= available) {
    return Error{"score_level " + std::to_string(level) + " not in the prepared frames (" +
                 std::to_string(available) + " levels)"};
  }
  if (!(std::abs(start.Determinant()) > 1e-6)) return Error{"singular start transform"};

  const double area = double(fj.width()) * fj.height();
  const CoarseGradientScorer scorer(fi, fj, level, abc.min_overlap_share * area, abc.score_smooth_px);
  if (!scorer.Valid(&why)) return Error{why};

  const double window = abc.window_px > 0 ? abc.window_px : 3.0 * abc.cell_px;
  const double distinct = abc.distinct_px > 0 ? abc.distinct_px
                          : abc.cell_px > 0   ? 0.5 * abc.cell_px
                                              : window / 6.0;
  Colony colony(scorer, start, window, abc.max_rotation_rad, fj.width(), fj.height());
  Random rng(abc.seed);

  auto random_params = [&]() { return Params{rng.Symmetric(), rng.Symmetric(), rng.Symmetric()}; };

  // Initial food sources: the start itself (elitism from the first cycle on:
  // the colony never does worse than odometry) and random ones in the window.
  std::vector<Source> sources(abc.population);
  for (int k = 0; k < abc.population; ++k) {
    sources[k].p = k == 0 ? Params{0, 0, 0} : random_params();
    sources[k].cost = colony.Evaluate(sources[k].p);
  }
  Source elite = *std::min_element(sources.begin(), sources.end(),
                                   [](const Source& a, const Source& b) { return a.cost < b.cost; });

  // v = x_k + phi (x_k - x_m) in one random component, clamped to the window;
  // greedy replacement, the trial counter counts failures.
  auto try_neighbour = [&](int k) {
    int m = rng.Below(abc.population - 1);
    if (m >= k) ++m;
    const int dim = rng.Below(3);
    Params v = sources[k].p;
    v[dim] = std::clamp(v[dim] + rng.Symmetric() * (v[dim] - sources[m].p[dim]), -1.0, 1.0);
    const double cost = colony.Evaluate(v);
    if (cost < sources[k].cost) {
      sources[k].p = v;
      sources[k].cost = cost;
      sources[k].trials = 0;
    } else {
      ++sources[k].trials;
    }
    if (cost < elite.cost) elite = Source{v, cost, 0};
  };

  for (int cycle = 0; cycle < abc.cycles; ++cycle) {
    // Employed bees: one trial per source.
    for (int k = 0; k < abc.population; ++k) try_neighbour(k);
    // Onlookers: as many trials again, drawn by fitness (roulette wheel).
    const std::vector<double> w = SelectionWeights(sources);
    double total = 0;
    for (double x : w) total += x;
    for (int n = 0; n < abc.population; ++n) {
      double r = rng.Uniform() * total;
      int k = 0;
      while (k + 1 < abc.population && r >= w[k]) r -= w[k++];
      try_neighbour(k);
    }
    // Scout: the most exhausted source past the abandon limit is replaced by
    // a random one, unless it holds the elite (kept, elitism).
    int worst = -1;
    for (int k = 0; k < abc.population; ++k) {
      if (sources[k].trials > abc.abandon_limit && (worst < 0 || sources[k].trials > sources[worst].trials) &&
          sources[k].p != elite.p) {
        worst = k;
      }
    }
    if (worst >= 0) {
      sources[worst].p = random_params();
      sources[worst].cost = colony.Evaluate(sources[worst].p);
      sources[worst].trials = 0;
      if (sources[worst].cost < elite.cost) elite = Source{sources[worst].p, sources[worst].cost, 0};
    }
  }

  AbcResult result;
  result.best = colony.Transform(elite.p);
  result.best_cost = elite.cost;
  result.evaluations = int(colony.archive().size());

  // Distinct minima of everything the colony scored, best first: the elite,
  // then the best candidate at least `distinct` px from all taken (3x3 grid).
  std::vector<Scored> archive = colony.archive();
  std::stable_sort(archive.begin(), archive.end(), [](const Scored& a, const Scored& b) { return a.cost < b.cost; });
  std::vector<Affine2> starts;
  for (const Scored& s : archive) {
    if (int(starts.size()) >= abc.klt_starts || !(s.cost < 1.0)) break;
    const Affine2 t = colony.Transform(s.p);
    bool far = true;
    for (const Affine2& u : starts) far = far && MaxGridDisplacement(t, u, fj.width(), fj.height()) >= distinct;
    if (far) starts.push_back(t);
  }

  // Fine KLT from each start; the answers that pass the core's criterion,
  // grouped by agreement.
  std::vector<KltResult> passed;
  bool have_first = false;
  for (const Affine2& t : starts) {
    KltResult r = RegisterPair(fi, fj, t, klt);
    ++result.klt_runs;
    if (!have_first) {
      result.klt = r;  // reported when nothing passes
      have_first = true;
    }
    if (!r.success) continue;
    bool same = false;
    for (KltResult& q : passed) {
      if (MaxGridDisplacement(r.T, q.T, fj.width(), fj.height()) < abc.agree_px) {
        same = true;
        if (r.e_grad < q.e_grad) q = r;
      }
    }
    if (!same) passed.push_back(r);
  }
  if (!have_first) {
    result.klt.T = result.best;
    result.klt.failure = "no candidate with enough overlap in the search window";
  }
  if (passed.size() == 1) {
    result.klt = passed[0];
  } else if (passed.size() > 1) {
    result.ambiguous = true;
    result.klt = passed[0];
    result.klt.success = false;
    result.klt.failure = "ambiguous: " + std::to_string(passed.size()) +
                         " distinct transforms pass (a neighbouring cell?)";
  }
  return result;
}

}  // namespace combwatch
