#include "sim/comb.h"

#include <algorithm>
#include <climits>
#include <cmath>

#include "sim/random.h"

namespace combwatch::sim::detail {
namespace {

constexpr double kSqrt3 = 1.7320508075688772;
constexpr float kCos30 = 0.8660254f;
// Width of the seam where the comb meets the wood, mm.
constexpr float kSeamMm = 0.45f;
constexpr float kMeanderMm = 0.8f;
constexpr float kWoodAlbedo = 0.80f;
constexpr float kHiveWallAlbedo = 0.06f;

// Logistic approximation of the standard normal CDF.
double NormalCdf(double x) { return 1.0 / (1.0 + std::exp(-1.702 * x)); }

}  // namespace

// A tiny direct-mapped cache: a scanline crosses each cell in a run of pixels,
// and walls make it alternate between two neighbours.
struct CombModel::CellCache {
  static constexpr int kSlots = 16;
  Cell slots[kSlots];
  const Cell& Get(const CombModel& model, int64_t q, int64_t r) {
    Cell& c = slots[static_cast<size_t>((q * 7 + r * 13) & (kSlots - 1))];
    if (c.q != q || c.r != r) model.MakeCell(q, r, &c);
    return c;
  }
};

CombModel::CombModel(const CombOptions& options, uint64_t seed, const NoiseTable* table, const RectMm& comb,
                     double px_mm)
    : options_(options), seed_(seed), comb_(comb), px_mm_(px_mm) {
  cell_mm_ = options.cell_mm;
  inv_cell_mm_ = 1.0 / cell_mm_;
  apothem_mm_ = 0.5 * cell_mm_;
  const uint64_t lattice = Hash(seed, kStreamLattice);
  const double angle = (ToUnit(Hash(lattice, 1)) - 0.5) * 0.08;  // a comb is never quite level
  cr_ = std::cos(angle);
  sr_ = std::sin(angle);
  lattice_ox_ = cell_mm_ * ToUnit(Hash(lattice, 2));
  lattice_oy_ = cell_mm_ * ToUnit(Hash(lattice, 3));
  warp_amp_mm_ = 0.07 * cell_mm_;

  const double honey = options.honey_fraction, capped = options.capped_fraction, brood = options.brood_fraction;
  t_honey_ = honey;
  t_capped_honey_ = honey + 0.5 * capped;
  t_capped_brood_ = honey + capped;
  t_larva_ = honey + capped + brood;
  // A fifth of the empty cells next to the brood hold pollen.
  t_pollen_ = t_larva_ + 0.2 * std::max(0.0, 1.0 - t_larva_);

  const double min_texel = 0.8 * px_mm;
  soft_mm_ = static_cast<float>(std::max(0.04, 0.7 * px_mm));
  wall_albedo_ = 0.62f;
  const uint64_t k = Hash(seed, kStreamTexture);
  const double s = cell_mm_ / 5.4;  // textures scale with the cell size
  {
    const Fbm warp_x(table, Hash(k, 1), 5.0 * s, 3, 0.45, 0.0);
    const Fbm warp_y(table, Hash(k, 2), 5.0 * s, 3, 0.45, 0.0);
    const Fbm wall_width(table, Hash(k, 3), 1.6 * s, 2, 0.5, 0.0);
    const Fbm age(table, Hash(k, 4), 9.0 * s, 2, 0.5, 0.0);
    // Finest feature ~6 mm * s; a 0.6 mm * s grid follows it closely (and,
    // being fixed in the world, is exact for every pose either way).
    const double margin = 2.0 + kMeanderMm;
    const double area = (comb.width() + 2 * margin) * (comb.height() + 2 * margin);
    const double spacing = std::max(0.6 * s, std::sqrt(area / 2e6));
    const double warp = warp_amp_mm_, wall = options.wall_mm;
    fields_ = FieldGrid<kFields>(comb.x0 - margin, comb.y0 - margin, comb.x1 + margin, comb.y1 + margin, spacing,
                                 [&](double x, double y, float* out) {
                                   out[kWarpX] = static_cast<float>(warp * warp_x(x, y));
                                   out[kWarpY] = static_cast<float>(warp * warp_y(x, y));
                                   out[kWallWidth] = static_cast<float>(
                                       wall * std::clamp(1.0 + 0.3 * wall_width(x, y), 0.5, 1.6));
                                   out[kAge] = static_cast<float>(1.0 + 0.10 * age(x, y));
                                 });
  }
  fine_ = Fbm(table, Hash(k, 5), 0.30, 4, 0.65, min_texel);
  porous_ = Fbm(table, Hash(k, 6), 0.06, 3, 0.7, min_texel);
  blob_ = Fbm(table, Hash(k, 13), 0.45 * s, 2, 0.5, std::max(min_texel, 0.2 * s));
  zone_ = Fbm(table, Hash(k, 7), 14.0 * s, 2, 0.5, 0.0);
  meander_ = Fbm(table, Hash(k, 8), 4.0, 2, 0.5, min_texel);
  grain_h_ = Fbm::Anisotropic(table, Hash(k, 9), 25.0, 0.45, min_texel);
  grain_v_ = Fbm::Anisotropic(table, Hash(k, 10), 0.45, 25.0, min_texel);
  grain_fine_h_ = Fbm::Anisotropic(table, Hash(k, 11), 6.0, 0.12, min_texel);
  grain_fine_v_ = Fbm::Anisotropic(table, Hash(k, 12), 0.12, 6.0, min_texel);
}

void CombModel::ToLattice(double x, double y, const float* fields, double* lx, double* ly) const {
  const double wx = x + fields[kWarpX];
  const double wy = y + fields[kWarpY];
  *lx = cr_ * wx + sr_ * wy + lattice_ox_;
  *ly = -sr_ * wx + cr_ * wy + lattice_oy_;
}

void CombModel::NearestCell(double lx, double ly, int64_t* q, int64_t* r) const {
  // Axial coordinates of a pointy-top lattice with centre spacing cell_mm_.
  const double fq = (lx - ly * (1.0 / kSqrt3)) * inv_cell_mm_;
  const double fr = (2.0 / kSqrt3) * ly * inv_cell_mm_;
  const double fs = -fq - fr;
  double rq = static_cast<double>(FloorToInt(fq + 0.5)), rr = static_cast<double>(FloorToInt(fr + 0.5)),
         rs = static_cast<double>(FloorToInt(fs + 0.5));
  const double dq = std::fabs(rq - fq), dr = std::fabs(rr - fr), ds = std::fabs(rs - fs);
  if (dq > dr && dq > ds) {
    rq = -rr - rs;
  } else if (dr > ds) {
    rr = -rq - rs;
  }
  *q = static_cast<int64_t>(rq);
  *r = static_cast<int64_t>(rr);
}

void CombModel::MakeCell(int64_t q, int64_t r, Cell* c) const {
  c->q = q;
  c->r = r;
  c->cx = cell_mm_ * (static_cast<double>(q) + 0.5 * static_cast<double>(r));
  c->cy = cell_mm_ * (kSqrt3 / 2) * static_cast<double>(r);
  const uint64_t h = Hash(seed_, kStreamCell, static_cast<uint64_t>(q), static_cast<uint64_t>(r));
  auto u = [&](uint64_t i) { return static_cast<float>(ToUnit(Hash(h, i))); };
  // Content: a quantile of the patchy zone field plus per-cell scatter.
  const double zone = 0.8 * zone_(c->cx, c->cy) + 0.6 * ToGaussian(Hash(h, 1));
  const double quantile = NormalCdf(zone);
  if (quantile < t_honey_) {
    c->type = u(2) < 0.3f ? kNectar : kHoney;
  } else if (quantile < t_capped_honey_) {
    c->type = kCappedHoney;
  } else if (quantile < t_capped_brood_) {
    c->type = kCappedBrood;
  } else if (quantile < t_larva_) {
    c->type = kLarva;
  } else if (quantile < t_pollen_) {
    c->type = kPollen;
  } else {
    c->type = u(2) < 0.2f ? kEgg : kEmpty;
  }
  // Old brood comb is darker than fresh wax.
  c->base = 0.12f + 0.12f * u(3);
  c->p0 = u(4);
  c->p1 = u(5);
  c->p2 = u(6);
  const float angle = 6.2831853f * u(7);
  c->gx = std::cos(angle);
  c->gy = std::sin(angle);
}

float CombModel::Interior(const Cell& c, float dx, float dy, float rho, float eo, float ho, float fine, double x,
                          double y) const {
  // Irregular outlines (pollen, nectar) follow a coarse field: a fine one would
  // make their smoothstep edges sharper than a pixel.
  const float blob = (c.type == kPollen || c.type == kNectar) ? blob_(x, y) : 0.f;
  // Looking into a 10 mm deep cell: the inner wall near the rim is brighter
  // than the bottom.
  float ring = Clamp01(1.f - eo / (0.35f * ho));
  ring *= ring;
  const float bottom = c.base * (1.f + 0.08f * fine + 0.5f * ring);
  const float s = soft_mm_;
  switch (c.type) {
    case kEgg: {
      const float scale = static_cast<float>(cell_mm_ / 5.4);
      const float ex = dx - 0.15f * ho * c.gy, ey = dy + 0.15f * ho * c.gx;
      const float along = ex * c.gx + ey * c.gy, across = -ex * c.gy + ey * c.gx;
      const float a = 0.75f * scale, b = 0.18f * scale;
      const float nr = std::sqrt((along * along) / (a * a) + (across * across) / (b * b));
      const float egg = Smoothstep(s, -s, (nr - 1.f) * b);
      const float shade = std::sqrt(Clamp01(1.f - nr * nr));
      return Mix(bottom, 0.62f + 0.12f * shade, egg);
    }
    case kPollen: {
      const float fill = ho * (0.55f + 0.4f * c.p0) + 0.15f * ho * blob;
      const float m = Smoothstep(-s, s, fill - rho);
      return Mix(bottom, (0.30f + 0.12f * c.p1) * (1.f + 0.10f * fine), m);
    }
    case kHoney:
    case kNectar: {
      float m = 1.f;
      if (c.type == kNectar) m = Smoothstep(-s, s, ho * (0.35f + 0.45f * c.p0) + 0.2f * ho * blob - rho);
      // Honey is smooth and dark; a soft glossy spot sits up-left in every
      // cell (light from one side).
      const float hx = dx + 0.22f * ho + 0.05f * ho * c.gx, hy = dy + 0.28f * ho + 0.05f * ho * c.gy;
      const float sigma = 0.22f * ho * (1.f + 0.3f * c.p2);
      const float gloss = 0.12f * std::exp(-(hx * hx + hy * hy) / (2.f * sigma * sigma));
      const float honey = (0.20f + 0.10f * c.p1) * (1.f + 0.15f * ring) * (1.f + 0.03f * fine) + gloss;
      return Mix(bottom, honey, m);
    }
    case kLarva: {
      // A C-shaped larva curled on the cell bottom; older ones fill the cell.
      const float r0 = ho * (0.22f + 0.33f * c.p0), tt = ho * (0.10f + 0.18f * c.p0);
      const float dr = rho - r0;
      const float tube = tt - std::fabs(dr);
      const float cosang = (dx * c.gx + dy * c.gy) / std::max(rho, 1e-4f);
      const float away_from_gap = Smoothstep(0.85f, 0.65f, cosang);
      const float shape = Smoothstep(-s, s, tube) * away_from_gap;
      if (shape <= 0.f) return bottom * 1.3f;
      const float shade = std::sqrt(Clamp01(1.f - (dr * dr) / (tt * tt)));
      // Body segments: rings across the tube.
      const float segments = 0.5f + 0.5f * std::cos(14.f * std::atan2(dy, dx));
      const float larva = 0.64f * (0.62f + 0.38f * shade) * (0.93f + 0.07f * segments) * (1.f + 0.04f * fine);
      // Brood food makes the bottom of a brood cell glisten.
      return Mix(bottom * 1.3f, larva, shape);
    }
    default:
      return bottom;
  }
}

float CombModel::Cap(const Cell& c, float rho, float eo, float half, float ho, float fine, double x, double y) const {
  const float dome = Clamp01(1.f - (rho * rho) / (static_cast<float>(apothem_mm_ * apothem_mm_)));
  const float edge = 0.82f + 0.18f * Smoothstep(-0.6f * half, 0.3f * ho, eo);
  const float porous = porous_(x, y);
  if (c.type == kCappedHoney) {
    return (0.62f + 0.08f * c.p1) * (0.94f + 0.06f * dome) * (1.f + 0.03f * fine + 0.03f * porous) * edge;
  }
  return (0.46f + 0.10f * c.p1) * (0.75f + 0.25f * dome) * (1.f + 0.04f * fine + 0.08f * porous) * edge;
}

float CombModel::CombAlbedo(double x, double y, const float* fields, float fine, CellCache* cache) const {
  double lx, ly;
  ToLattice(x, y, fields, &lx, &ly);
  int64_t q, r;
  NearestCell(lx, ly, &q, &r);
  const Cell& c = cache->Get(*this, q, r);
  const float dx = static_cast<float>(lx - c.cx), dy = static_cast<float>(ly - c.cy);
  const float adx = std::fabs(dx), ady = std::fabs(dy);
  const float hexd = std::max(adx, 0.5f * adx + kCos30 * ady);
  const float rho = std::sqrt(dx * dx + dy * dy);
  const float h = static_cast<float>(apothem_mm_);
  const float half = 0.5f * fields[kWallWidth];
  const float e = h - hexd;    // distance to the wall crest (the Voronoi edge)
  const float ho = h - half;   // apothem of the opening
  // Opening: a hexagon with corners rounded off by wax fillets.
  const float eo = std::min(ho - hexd, 1.06f * ho - rho);
  const float crest = Clamp01(1.f - e / half);
  float value = wall_albedo_ * (0.72f + 0.28f * crest * crest) * (1.f + 0.06f * fine);
  // Content effects vanish before the Voronoi edge (eo = -half there), so the
  // switch of the nearest cell is invisible.
  const float s = std::min(soft_mm_, 0.4f * half);
  const float open = Smoothstep(-s, s, eo);
  if (open > 0.f) value = Mix(value, Interior(c, dx, dy, rho, eo, ho, fine, x, y), open);
  if (c.type == kCappedHoney || c.type == kCappedBrood) {
    const float sc = std::min(soft_mm_, 0.3f * half);
    const float cap = Smoothstep(-0.6f * half - sc, -0.6f * half + sc, eo);
    if (cap > 0.f) value = Mix(value, Cap(c, rho, eo, half, ho, fine, x, y), cap);
  }
  return value;
}

float CombModel::WoodAlbedo(double x, double y, float fine) const {
  const double ox = std::max(comb_.x0 - x, x - comb_.x1), oy = std::max(comb_.y0 - y, y - comb_.y1);
  const float vertical = Smoothstep(-1.f, 1.f, static_cast<float>(ox - oy));
  float grain = 0.f;
  if (vertical < 1.f) grain += (1.f - vertical) * (grain_h_(x, y) + 0.5f * grain_fine_h_(x, y));
  if (vertical > 0.f) grain += vertical * (grain_v_(x, y) + 0.5f * grain_fine_v_(x, y));
  const float wood = kWoodAlbedo * (1.f + 0.07f * grain + 0.025f * fine);
  const float bar = static_cast<float>(options_.frame_bar_mm);
  const float outside = static_cast<float>(std::max(ox, oy));
  return Mix(wood, kHiveWallAlbedo * (1.f + 0.2f * fine), Smoothstep(bar - 0.3f, bar + 0.3f, outside));
}

float CombModel::Evaluate(double x, double y, float fine, CellCache* cache) const {
  // Signed distance into the comb rectangle; the edge meanders.
  const double inside = std::min(std::min(x - comb_.x0, comb_.x1 - x), std::min(y - comb_.y0, comb_.y1 - y));
  const float reach = kMeanderMm + 4.f * kSeamMm;
  float fields[kFields];
  if (inside > reach) {
    fields_.Sample(x, y, fields);
    return CombAlbedo(x, y, fields, fine, cache) * fields[kAge];
  }
  if (inside < -reach) return WoodAlbedo(x, y, fine);
  fields_.Sample(x, y, fields);
  const float d = static_cast<float>(inside) + kMeanderMm * std::clamp(meander_(x, y), -1.f, 1.f);
  // The comb edge is a strong edge: soften it a little more.
  const float s = std::max(0.12f, 1.5f * static_cast<float>(px_mm_));
  const float m = Smoothstep(-s, s, d);
  float value = 0.f;
  if (m > 0.f) value += m * CombAlbedo(x, y, fields, fine, cache) * fields[kAge];
  if (m < 1.f) value += (1.f - m) * WoodAlbedo(x, y, fine);
  // A dark seam where the wax meets the wood.
  return value * (1.f - 0.55f * std::exp(-(d * d) / (kSeamMm * kSeamMm)));
}

void CombModel::RenderRun(double x_mm, double y_mm, double dx_mm, double dy_mm, int n, float* out) const {
  CellCache cache;
  // The fine texture goes first into `out`, then each point overwrites its own.
  fine_.Run(x_mm, y_mm, dx_mm, dy_mm, n, out);
  for (int i = 0; i < n; ++i) out[i] = Evaluate(x_mm + i * dx_mm, y_mm + i * dy_mm, out[i], &cache);
}

}  // namespace combwatch::sim::detail
