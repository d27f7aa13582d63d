#include "core/register3d/search.h"

#include <algorithm>
#include <cmath>
#include <random>

namespace combwatch::register3d {

Eigen::Isometry3d PlanarPose(double theta_rad, double tx, double tz) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(theta_rad, Eigen::Vector3d::UnitY()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(tx, 0, tz);
  return T;
}

bool CostOptions::IsValid(std::string* error) const {
  if (!(inlier_distance > 0)) { *error = "cost inlier_distance must be > 0"; return false; }
  if (min_overlap == 0) { *error = "cost min_overlap must be >= 1"; return false; }
  if (!(sensor_range > 0)) { *error = "cost sensor_range must be > 0"; return false; }
  return true;
}

namespace {

// R p + t, written out. Under the sanitizers' instrumentation GCC does not
// inline Eigen's fixed-size product, and a call per scene point was most of
// the search's time under ASan; the sums are Eigen's, in its order.
inline Eigen::Vector3f Moved(const Eigen::Matrix3f& R, const Eigen::Vector3f& t, const Eigen::Vector3f& p) {
  Eigen::Vector3f q;
  for (int i = 0; i < 3; ++i) q[i] = R(i, 0) * p[0] + R(i, 1) * p[1] + R(i, 2) * p[2] + t[i];
  return q;
}

// Whether q lies outside the box [lower, upper], coordinate by coordinate.
inline bool Outside(const Eigen::Vector3f& q, const Eigen::Vector3f& lower, const Eigen::Vector3f& upper) {
  return (q[0] < lower[0]) | (q[1] < lower[1]) | (q[2] < lower[2]) | (q[0] > upper[0]) | (q[1] > upper[1]) | (q[2] > upper[2]);
}

}  // namespace

void OverlapCost::Evaluate(FoodSource* s) const {
  ++evaluations_;
  const auto& x = s->x;
  const Eigen::Matrix3f R = Eigen::AngleAxisf(static_cast<float>(x[6]), Eigen::Vector3f::UnitY()).toRotationMatrix();
  const Eigen::Vector3f t(static_cast<float>(x[7]), 0.f, static_cast<float>(x[8]));
  const Eigen::Vector3f upper(x[0], x[1], x[2]), lower(x[3], x[4], x[5]);
  if (options_.consensus) {
    size_t supported = 0, contradicted = 0;
    const float inlier = static_cast<float>(std::min(options_.inlier_distance * inlier_scale_, grid_.max_distance())), cell = static_cast<float>(grid_.cell_size());
    for (const auto& p : scene_) {
      const Eigen::Vector3f q = Moved(R, t, p);
      float along, tangential;
      if (!grid_.Residual(q, &along, &tangential)) continue;
      if (along >= inlier) { ++contradicted; continue; }
      if (tangential >= cell) continue;
      if (Outside(q, lower, upper)) continue;
      ++supported;
    }
    s->overlap = supported;
    const double d1 = options_.sensor_range;
    if (supported == 0) { s->cost = 2 * d1; return; }
    const double e = 1 + (options_.contradiction_weight * contradicted - static_cast<double>(supported)) / scene_.size();
    const double a_th = static_cast<double>(options_.min_overlap);
    s->cost = supported >= options_.min_overlap ? e : e + d1 * (a_th - supported) / a_th;
    return;
  }
  double sum = 0;
  size_t inside = 0, overlap = 0;
  for (const auto& p : scene_) {
    const Eigen::Vector3f q = Moved(R, t, p);
    if (Outside(q, lower, upper)) continue;
    ++inside;
    const double d = grid_.PlaneDistance(q);
    sum += d;
    if (d < options_.inlier_distance) ++overlap;
  }
  s->overlap = overlap;
  const double d1 = options_.sensor_range;
  if (overlap == 0 || inside == 0) {
    s->cost = 2 * d1;
    return;
  }
  // Scene points the box leaves out count at the truncation distance: a box cut
  // down to a small patch that happens to fit must not look better than the overlap.
  const double e = (sum + static_cast<double>(scene_.size() - inside) * grid_.max_distance()) / scene_.size();
  const double a_th = static_cast<double>(options_.min_overlap);
  s->cost = overlap >= options_.min_overlap ? e : e + d1 * (a_th - overlap) / a_th;
}

void SearchBounds::Clamp(SourceVector* x) const {
  for (int j = 0; j < kSourceDims; ++j) (*x)[j] = std::clamp((*x)[j], lower[j], upper[j]);
  for (int k = 0; k < 3; ++k) {
    if ((*x)[3 + k] > (*x)[k]) std::swap((*x)[3 + k], (*x)[k]);  // l_k <= u_k
  }
}

bool SearchBounds::IsValid(std::string* error) const {
  for (int j = 0; j < kSourceDims; ++j) {
    if (!std::isfinite(lower[j]) || !std::isfinite(upper[j]) || lower[j] > upper[j]) {
      *error = "search bounds: component " + std::to_string(j) + " has lower > upper or is not finite";
      return false;
    }
  }
  return true;
}

namespace {

SourceVector RandomSource(const SearchBounds& b, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u01(0, 1);
  SourceVector x;
  for (int j = 0; j < kSourceDims; ++j) x[j] = b.lower[j] + u01(rng) * (b.upper[j] - b.lower[j]);
  b.Clamp(&x);
  return x;
}

bool Better(const FoodSource& a, const FoodSource& b) { return a.cost < b.cost; }

// Member i of an initial population of n: 0 the seed, then `grid` members at
// the seed with theta evenly over its bounds, then random ones.
SourceVector InitialMember(int i, int grid, const SourceVector& seed, const SearchBounds& b, std::mt19937_64& rng) {
  if (i == 0) return seed;
  if (i <= grid) {
    SourceVector x = seed;
    x[6] = b.lower[6] + (i - 0.5) / grid * (b.upper[6] - b.lower[6]);
    return x;
  }
  return RandomSource(b, rng);
}

// The graduated schedule's scale at iteration it of n.
double InlierScale(double start, int it, int n) {
  if (start <= 1) return 1;
  if (4 * it < n) return start;
  if (2 * it < n) return std::sqrt(start);
  return 1;
}

int GridMembers(double share, int n) { return std::clamp(static_cast<int>(std::lround(share * n)), 0, n - 1); }

}  // namespace

bool AbcOptions::IsValid(std::string* error) const {
  if (population < 4 || population % 2) { *error = "abc population must be even and >= 4"; return false; }
  if (cycles < 1) { *error = "abc cycles must be >= 1"; return false; }
  if (trial_limit < 0) { *error = "abc trial_limit must be >= 0"; return false; }
  if (!(theta_grid_share >= 0 && theta_grid_share <= 1)) { *error = "abc theta_grid_share must be in [0, 1]"; return false; }
  return true;
}

SearchResult AbcSearch(const OverlapCost& cost, const SearchBounds& bounds, const SourceVector& seed, const AbcOptions& o) {
  std::mt19937_64 rng(o.seed);
  std::uniform_real_distribution<double> u01(0, 1), phi_dist(-1, 1);
  const int sources = o.population / 2;
  const int limit = o.trial_limit > 0 ? o.trial_limit : std::max(1, sources * kSourceDims / 2);
  const size_t evals_before = cost.evaluations();
  std::vector<FoodSource> food(sources);
  std::vector<int> trials(sources, 0);
  for (int i = 0; i < sources; ++i) {
    food[i].x = InitialMember(i, GridMembers(o.theta_grid_share, sources), seed, bounds, rng);
    if (i == 0) cost.SetInlierScale(InlierScale(o.inlier_start_scale, 0, o.cycles));
    bounds.Clamp(&food[i].x);
    cost.Evaluate(&food[i]);
  }
  FoodSource best = *std::min_element(food.begin(), food.end(), Better);

  auto try_neighbour = [&](int i) {
    std::uniform_int_distribution<int> pick_j(0, kSourceDims - 1), pick_k(0, sources - 2);
    const int j = pick_j(rng);
    int k = pick_k(rng);
    if (k >= i) ++k;
    FoodSource v = food[i];
    v.x[j] = food[i].x[j] + phi_dist(rng) * (food[i].x[j] - food[k].x[j]);
    bounds.Clamp(&v.x);
    cost.Evaluate(&v);
    if (v.cost < food[i].cost) {
      food[i] = v;
      trials[i] = 0;
      if (Better(v, best)) best = v;
    } else {
      ++trials[i];
    }
  };

  int cycle = 0;
  double scale = InlierScale(o.inlier_start_scale, 0, o.cycles);
  for (; cycle < o.cycles; ++cycle) {
    if (const double sc = InlierScale(o.inlier_start_scale, cycle, o.cycles); sc != scale) {  // re-evaluate at the new distance
      scale = sc;
      cost.SetInlierScale(sc);
      for (auto& f : food) cost.Evaluate(&f);
      best = *std::min_element(food.begin(), food.end(), Better);
    }
    for (int i = 0; i < sources; ++i) try_neighbour(i);  // employed bees
    std::vector<double> fit(sources);
    double total = 0;
    for (int i = 0; i < sources; ++i) total += fit[i] = 1.0 / (1.0 + food[i].cost);
    for (int n = 0; n < sources; ++n) {  // onlookers, roulette on fitness
      double r = u01(rng) * total;
      int i = 0;
      while (i < sources - 1 && r > fit[i]) r -= fit[i++];
      try_neighbour(i);
    }
    for (int i = 0; i < sources; ++i) {  // scouts
      if (trials[i] <= limit) continue;
      if (food[i].x == best.x) { trials[i] = 0; continue; }  // elitism: the best stays
      food[i].x = RandomSource(bounds, rng);
      cost.Evaluate(&food[i]);
      trials[i] = 0;
      if (Better(food[i], best)) best = food[i];
    }
  }
  cost.SetInlierScale(1);
  std::vector<FoodSource> final_sources = food;
  if (std::none_of(food.begin(), food.end(), [&](const FoodSource& f) { return f.x == best.x; })) final_sources.push_back(best);
  std::stable_sort(final_sources.begin(), final_sources.end(), Better);
  return {best, cycle, cost.evaluations() - evals_before, std::move(final_sources)};
}

bool GaOptions::IsValid(std::string* error) const {
  if (population < 4) { *error = "ga population must be >= 4"; return false; }
  if (generations < 1) { *error = "ga generations must be >= 1"; return false; }
  if (crossover_rate < 0 || crossover_rate > 1 || mutation_rate < 0 || mutation_rate > 1) { *error = "ga rates must be in [0, 1]"; return false; }
  if (blend_alpha < 0 || mutation_sigma <= 0) { *error = "ga blend_alpha must be >= 0 and mutation_sigma > 0"; return false; }
  if (tournament < 1 || tournament > population) { *error = "ga tournament must be in [1, population]"; return false; }
  if (elite < 0 || elite >= population) { *error = "ga elite must be in [0, population)"; return false; }
  if (!(theta_grid_share >= 0 && theta_grid_share <= 1)) { *error = "ga theta_grid_share must be in [0, 1]"; return false; }
  return true;
}

SearchResult GaSearch(const OverlapCost& cost, const SearchBounds& bounds, const SourceVector& seed, const GaOptions& o) {
  std::mt19937_64 rng(o.seed);
  std::uniform_real_distribution<double> u01(0, 1);
  std::normal_distribution<double> gauss(0, 1);
  std::uniform_int_distribution<int> pick(0, o.population - 1);
  const size_t evals_before = cost.evaluations();
  std::vector<FoodSource> pop(o.population);
  for (int i = 0; i < o.population; ++i) {
    pop[i].x = InitialMember(i, GridMembers(o.theta_grid_share, o.population), seed, bounds, rng);
    if (i == 0) cost.SetInlierScale(InlierScale(o.inlier_start_scale, 0, o.generations));
    bounds.Clamp(&pop[i].x);
    cost.Evaluate(&pop[i]);
  }
  auto tournament = [&]() -> const FoodSource& {
    int winner = pick(rng);
    for (int t = 1; t < o.tournament; ++t) {
      const int c = pick(rng);
      if (Better(pop[c], pop[winner])) winner = c;
    }
    return pop[winner];
  };
  int gen = 0;
  double scale = InlierScale(o.inlier_start_scale, 0, o.generations);
  for (; gen < o.generations; ++gen) {
    if (const double sc = InlierScale(o.inlier_start_scale, gen, o.generations); sc != scale) {  // re-evaluate at the new distance
      scale = sc;
      cost.SetInlierScale(sc);
      for (auto& f : pop) cost.Evaluate(&f);
    }
    std::sort(pop.begin(), pop.end(), Better);
    std::vector<FoodSource> next(pop.begin(), pop.begin() + o.elite);
    while (static_cast<int>(next.size()) < o.population) {
      FoodSource a = tournament(), b = tournament();
      if (u01(rng) < o.crossover_rate) {
        for (int j = 0; j < kSourceDims; ++j) {
          const double lo = std::min(a.x[j], b.x[j]), hi = std::max(a.x[j], b.x[j]), span = hi - lo;
          std::uniform_real_distribution<double> blend(lo - o.blend_alpha * span, hi + o.blend_alpha * span + 1e-300);
          a.x[j] = blend(rng);
          b.x[j] = blend(rng);
        }
      }
      for (FoodSource* child : {&a, &b}) {
        for (int j = 0; j < kSourceDims; ++j)
          if (u01(rng) < o.mutation_rate) child->x[j] += gauss(rng) * o.mutation_sigma * (bounds.upper[j] - bounds.lower[j]);
        bounds.Clamp(&child->x);
        cost.Evaluate(child);
        if (static_cast<int>(next.size()) < o.population) next.push_back(*child);
      }
    }
    pop = std::move(next);
  }
  cost.SetInlierScale(1);
  std::stable_sort(pop.begin(), pop.end(), Better);
  const FoodSource best = pop.front();
  return {best, gen, cost.evaluations() - evals_before, std::move(pop)};
}

}  // namespace combwatch::register3d
