#include "sim/bees.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

#include "sim/random.h"

namespace combwatch::sim::detail {
namespace {

constexpr double kTwoPi = 6.283185307179586;
constexpr float kShadowStrength = 0.22f;
constexpr float kShadowSoftMm = 0.7f;
// Local coverage of a cluster: bees lie on top of each other.
constexpr double kClusterCoverage = 2.2;
constexpr double kBeesPerCluster = 30;

// Approximate signed distance to an ellipse (negative inside), good near the
// boundary; nr2 receives the squared normalised radius.
inline float EllipseSd(float dx, float dy, float inv_a, float inv_b, float* nr2) {
  const float nx = dx * inv_a, ny = dy * inv_b;
  const float f = nx * nx + ny * ny;
  *nr2 = f;
  const float gx = nx * inv_a, gy = ny * inv_b;
  return (f - 1.f) / (2.f * std::sqrt(gx * gx + gy * gy) + 1e-6f);
}

// Narrows [lo, hi] to the canvas steps i where p0 + i dp is in [a, b].
inline bool Slab(double p0, double dp, double a, double b, double* lo, double* hi) {
  if (std::fabs(dp) < 1e-12) return p0 >= a && p0 <= b;
  double t0 = (a - p0) / dp, t1 = (b - p0) / dp;
  if (t0 > t1) std::swap(t0, t1);
  *lo = std::max(*lo, t0);
  *hi = std::min(*hi, t1);
  return *lo <= *hi;
}

// Calls f(pixel index, x, y) for every canvas pixel whose local point
// m(i, j) falls in the rectangle [x0, x1] x [y0, y1].
template <typename F>
void ForEachInRect(const Affine2& m, double x0, double x1, double y0, double y1, int width, int height, F&& f) {
  const Affine2 inv = m.Inverse();
  double vmin = std::numeric_limits<double>::infinity(), vmax = -vmin;
  const double xs[2] = {x0, x1}, ys[2] = {y0, y1};
  for (double x : xs) {
    for (double y : ys) {
      double u, v;
      inv.Apply(x, y, &u, &v);
      vmin = std::min(vmin, v);
      vmax = std::max(vmax, v);
    }
  }
  const int j0 = static_cast<int>(std::max(0.0, std::floor(vmin)));
  const int j1 = static_cast<int>(std::min(height - 1.0, std::ceil(vmax)));
  for (int j = j0; j <= j1; ++j) {
    const double lx0 = m.b * j + m.tx, ly0 = m.d * j + m.ty;
    double lo = 0, hi = width - 1;
    if (!Slab(lx0, m.a, x0, x1, &lo, &hi) || !Slab(ly0, m.c, y0, y1, &lo, &hi)) continue;
    const int i0 = static_cast<int>(std::ceil(lo)), i1 = static_cast<int>(std::floor(hi));
    for (int i = i0; i <= i1; ++i) {
      f(static_cast<size_t>(j) * width + i, static_cast<float>(lx0 + m.a * i), static_cast<float>(ly0 + m.c * i));
    }
  }
}

inline void Accumulate(float* heat, size_t idx, float alpha) {
  if (heat) heat[idx] = 1.f - (1.f - heat[idx]) * (1.f - alpha);
}

// Below this transmittance a pixel counts as covered (< 0.1 grey level).
constexpr float kCovered = 1e-3f;

// Front-to-back "under": a layer of albedo v and opacity alpha below those drawn.
inline void Under(float* color, float* transmit, float v, float alpha) {
  *color += *transmit * alpha * v;
  *transmit *= 1.f - alpha;
}

}  // namespace

BeeColony::BeeColony(const BeeOptions& options, uint64_t seed, const NoiseTable* table, const RectMm& comb,
                     double px_mm)
    : seed_(seed), table_(table), comb_(comb), px_mm_(px_mm) {
  const double sx = options.body_length_mm / 13.0, sy = options.body_width_mm / 4.5;
  Shape& s = shape_;
  s.head = {5.1 * sx, 0, 1.05 * sx, 1.4 * sy};
  s.eye = {5.0 * sx, 1.05 * sy, 0.8 * sx, 0.36 * sy};
  s.thorax = {1.95 * sx, 0, 2.1 * sx, 1.95 * sy};
  s.abdomen = {-3.0 * sx, 0, 3.5 * sx, 2.2 * sy};
  // Everything of the body pass lies inside `bound` (with its soft edges);
  // the shadow is offset down-right (light from the top-left).
  s.bound = {-0.3 * sx, 0, 6.5 * sx + 1.0, 2.75 * sy + 1.0};
  s.shadow = {-0.3 * sx + 0.25, 0.25, 6.5 * sx - 0.1, 2.5 * sy - 0.1};
  s.wing_base_x = 1.6 * sx;
  s.wing_base_y = 0.55 * sy;
  s.wing_a = 3.4 * sx;
  s.wing_b = 0.7 * sy;
  s.wing_angle = 0.12;
  // Legs mostly hide under the body; tarsi and knees stick out.
  s.limbs[0] = {2.6 * sx, 1.0 * sy, 3.1 * sx, 2.3 * sy, 4.1 * sx, 2.7 * sy};    // front leg
  s.limbs[1] = {1.7 * sx, 1.2 * sy, 1.4 * sx, 2.7 * sy, 0.5 * sx, 3.3 * sy};    // middle leg
  s.limbs[2] = {0.7 * sx, 1.2 * sy, -0.6 * sx, 2.8 * sy, -2.9 * sx, 3.2 * sy};  // hind leg
  s.limbs[3] = {6.0 * sx, 0.4 * sy, 6.5 * sx, 0.8 * sy, 7.5 * sx, 1.6 * sy};    // antenna
  s.leg_radius = 0.12 * 0.5 * (sx + sy);
  s.antenna_radius = 0.06 * 0.5 * (sx + sy);
  s.reach = std::hypot(std::fabs(s.bound.cx) + s.bound.a, s.bound.b);
  for (int l = 0; l < 4; ++l) {
    for (int p = 0; p < 3; ++p) {
      // Limbs rotate by up to ~0.5 rad about their base.
      const double r = std::hypot(s.limbs[l][2 * p], s.limbs[l][2 * p + 1]) + 0.5 * options.body_length_mm * 0.1;
      s.reach = std::max(s.reach, r + 0.3 * sx);
    }
  }

  const double min_texel = 0.8 * px_mm / max_scale_;
  const uint64_t k = Hash(seed, kStreamTexture, 100);
  hair_ = Fbm(table, Hash(k, 1), 0.08, 3, 0.7, min_texel);
  wing_tex_ = Fbm(table, Hash(k, 2), 0.35, 2, 0.5, min_texel);

  // The confidence-weighted area of a neutral bee, rendered finely.
  {
    Bee neutral;
    const double px = std::max(0.01, options.body_length_mm / 300.0);
    const int n = static_cast<int>(std::ceil(2 * s.reach / px)) + 2;
    std::vector<float> color(static_cast<size_t>(n) * n, 0.f), transmit(color.size(), 1.f), heat(color.size(), 0.f);
    const double c = 0.5 * (n - 1) * px;
    const Affine2 canvas_to_mm{px, 0, -c, 0, px, -c};
    Render(BeeState{&neutral, 0, 0, 0}, canvas_to_mm, n, n, BeeLayers{color.data(), transmit.data(), heat.data()});
    double sum = 0;
    for (float h : heat) sum += h;
    bee_area_mm2_ = sum * px * px;
  }
  Place(options, comb);
}

void BeeColony::Place(const BeeOptions& options, const RectMm& comb) {
  const double comb_area = comb.width() * comb.height();
  const size_t count = static_cast<size_t>(std::llround(options.coverage * comb_area / bee_area_mm2_));
  const size_t clustered = static_cast<size_t>(std::llround(options.cluster_fraction * count));
  const size_t clusters = clustered == 0 ? 0 : std::max<size_t>(1, std::llround(clustered / kBeesPerCluster));
  struct Cluster {
    double x, y, radius;
  };
  std::vector<Cluster> cluster_list;
  Rng rng(seed_, kStreamCluster);
  for (size_t c = 0; c < clusters; ++c) {
    const size_t members = clustered / clusters + (c < clustered % clusters ? 1 : 0);
    const double radius = std::sqrt(members * bee_area_mm2_ / (std::numbers::pi * kClusterCoverage));
    const double inset_x = std::min(0.5 * radius, 0.5 * comb.width()), inset_y = std::min(0.5 * radius, 0.5 * comb.height());
    cluster_list.push_back({rng.Uniform(comb.x0 + inset_x, comb.x1 - inset_x),
                            rng.Uniform(comb.y0 + inset_y, comb.y1 - inset_y), radius});
  }

  bees_.resize(count);
  for (size_t i = 0; i < count; ++i) {
    Bee& b = bees_[i];
    b.key = Hash(seed_, kStreamBee, i);
    auto u = [&](uint64_t j) { return ToUnit(Hash(b.key, j)); };
    auto g = [&](uint64_t j) { return ToGaussian(Hash(b.key, j)); };
    b.clustered = i < clustered;
    if (b.clustered) {
      const Cluster& c = cluster_list[i % clusters];
      const double r = c.radius * std::sqrt(u(1)), a = kTwoPi * u(2);
      b.home_x = c.x + r * std::cos(a);
      b.home_y = c.y + r * std::sin(a);
    } else {
      b.home_x = comb.x0 + comb.width() * u(1);
      b.home_y = comb.y0 + comb.height() * u(2);
    }
    b.home_x = std::clamp(b.home_x, comb.x0, comb.x1);
    b.home_y = std::clamp(b.home_y, comb.y0, comb.y1);
    const bool still = u(3) < options.still_fraction;
    b.knot_s = 3.0 + 2.0 * u(4);
    b.phase = u(5);
    // Walking bees: the knot disk radius sets the mean speed (about R / knot_s).
    const double speed = options.speed_mm_per_s * (0.5 + u(6)) * (b.clustered ? 0.4 : 1.0);
    b.wander_mm = still ? 0.0 : speed * b.knot_s;
    max_wander_mm_ = std::max(max_wander_mm_, b.wander_mm);
    b.heading0 = kTwoPi * u(7);
    b.scale = static_cast<float>(std::clamp(1.0 + 0.05 * g(8), 0.88, max_scale_));
    b.depth = static_cast<float>(u(9));
    b.brightness = static_cast<float>(0.29 + 0.16 * u(10));
    // Bees higher up a cluster are closer to the light.
    if (b.clustered) b.brightness *= 0.9f + 0.2f * b.depth;
    b.stripe = static_cast<float>(0.18 + 0.2 * u(11));
    b.wing_alpha = static_cast<float>(0.28 + 0.17 * u(12));
    b.in_cell = still && !b.clustered && u(13) < 0.15;
    b.tex_ox = 1000.0 * u(14);
    b.tex_oy = 1000.0 * u(15);
    for (int l = 0; l < 8; ++l) b.limb_angle[l] = static_cast<float>((l % 4 == 3 ? 0.25 : 0.15) * g(16 + l));
  }

  grid_mm_ = std::max(10.0, 2.0 * shape_.reach * max_scale_);
  grid_w_ = std::max(1, static_cast<int>(std::ceil(comb.width() / grid_mm_)));
  grid_h_ = std::max(1, static_cast<int>(std::ceil(comb.height() / grid_mm_)));
  grid_.assign(static_cast<size_t>(grid_w_) * grid_h_, {});
  for (size_t i = 0; i < count; ++i) {
    const int gx = std::clamp(static_cast<int>((bees_[i].home_x - comb.x0) / grid_mm_), 0, grid_w_ - 1);
    const int gy = std::clamp(static_cast<int>((bees_[i].home_y - comb.y0) / grid_mm_), 0, grid_h_ - 1);
    grid_[static_cast<size_t>(gy) * grid_w_ + gx].push_back(static_cast<uint32_t>(i));
  }
}

BeeState BeeColony::StateAt(size_t i, double t) const {
  const Bee& b = bees_[i];
  if (b.wander_mm <= 0) return {&b, b.home_x, b.home_y, b.heading0};
  const double tt = t / b.knot_s + b.phase;
  const double fl = std::floor(tt);
  const int64_t n = static_cast<int64_t>(fl);
  const double f = tt - fl;
  double px[4], py[4];
  for (int k = 0; k < 4; ++k) {
    const uint64_t h = Hash(seed_, kStreamBeeKnot, b.key, static_cast<uint64_t>(n - 1 + k));
    const double r = b.wander_mm * std::sqrt(ToUnit(Hash(h, 1))), a = kTwoPi * ToUnit(Hash(h, 2));
    px[k] = std::clamp(b.home_x + r * std::cos(a), comb_.x0 - 3.0, comb_.x1 + 3.0);
    py[k] = std::clamp(b.home_y + r * std::sin(a), comb_.y0 - 3.0, comb_.y1 + 3.0);
  }
  auto spline = [f](const double* p, double* pos, double* vel) {
    const double c1 = -p[0] + p[2], c2 = 2 * p[0] - 5 * p[1] + 4 * p[2] - p[3], c3 = -p[0] + 3 * p[1] - 3 * p[2] + p[3];
    *pos = 0.5 * (2 * p[1] + f * (c1 + f * (c2 + f * c3)));
    *vel = 0.5 * (c1 + f * (2 * c2 + f * 3 * c3));
  };
  BeeState s{&b, 0, 0, b.heading0};
  double vx, vy;
  spline(px, &s.x_mm, &vx);
  spline(py, &s.y_mm, &vy);
  if (vx * vx + vy * vy > 1e-12) s.heading = std::atan2(vy, vx);
  return s;
}

void BeeColony::Near(const RectMm& box, double t, std::vector<BeeState>* out) const {
  out->clear();
  if (bees_.empty()) return;
  const double pad = max_wander_mm_ + 3.0 + shape_.reach * max_scale_;
  const int gx0 = std::clamp(static_cast<int>(std::floor((box.x0 - pad - comb_.x0) / grid_mm_)), 0, grid_w_ - 1);
  const int gx1 = std::clamp(static_cast<int>(std::floor((box.x1 + pad - comb_.x0) / grid_mm_)), 0, grid_w_ - 1);
  const int gy0 = std::clamp(static_cast<int>(std::floor((box.y0 - pad - comb_.y0) / grid_mm_)), 0, grid_h_ - 1);
  const int gy1 = std::clamp(static_cast<int>(std::floor((box.y1 + pad - comb_.y0) / grid_mm_)), 0, grid_h_ - 1);
  for (int gy = gy0; gy <= gy1; ++gy) {
    for (int gx = gx0; gx <= gx1; ++gx) {
      for (uint32_t i : grid_[static_cast<size_t>(gy) * grid_w_ + gx]) {
        const BeeState s = StateAt(i, t);
        const double r = shape_.reach * s.bee->scale;
        if (s.x_mm + r < box.x0 || s.x_mm - r > box.x1 || s.y_mm + r < box.y0 || s.y_mm - r > box.y1) continue;
        out->push_back(s);
      }
    }
  }
  std::sort(out->begin(), out->end(), [](const BeeState& a, const BeeState& b) {
    if (a.bee->depth != b.bee->depth) return a.bee->depth > b.bee->depth;
    return a.bee->key > b.bee->key;
  });
}

void BeeColony::Render(const BeeState& state, const Affine2& canvas_to_mm, int width, int height,
                       const BeeLayers& layers) const {
  const Bee& b = *state.bee;
  const double c = std::cos(state.heading), s = std::sin(state.heading), inv = 1.0 / b.scale;
  const Affine2 world_to_local{c * inv, s * inv, -(c * state.x_mm + s * state.y_mm) * inv,
                               -s * inv, c * inv, (s * state.x_mm - c * state.y_mm) * inv};
  const Affine2 canvas_to_local = world_to_local * canvas_to_mm;
  const float px_local = static_cast<float>(std::sqrt(std::fabs(canvas_to_local.Determinant())));
  // Top first: the body (with wings and shadow), then the legs under it.
  RenderBody(b, canvas_to_local, px_local, width, height, layers);
  if (!b.in_cell) RenderLimbs(b, canvas_to_local, px_local, width, height, layers);
}

void BeeColony::RenderLimbs(const Bee& b, const Affine2& canvas_to_local, float px_local, int width, int height,
                            const BeeLayers& layers) const {
  const float soft = std::max(0.05f, 0.8f * px_local);
  for (int l = 0; l < 8; ++l) {
    const auto& t = shape_.limbs[l % 4];
    const double side = l < 4 ? 1.0 : -1.0;
    const bool antenna = l % 4 == 3;
    const float radius = static_cast<float>(antenna ? shape_.antenna_radius : shape_.leg_radius);
    const float albedo = b.brightness * (antenna ? 0.6f : 0.55f);
    // Rotate the limb about its base.
    const double a = b.limb_angle[l] * side, ca = std::cos(a), sa = std::sin(a);
    double pts[3][2];
    pts[0][0] = t[0];
    pts[0][1] = side * t[1];
    for (int p = 1; p < 3; ++p) {
      const double dx = t[2 * p] - t[0], dy = side * t[2 * p + 1] - pts[0][1];
      pts[p][0] = t[0] + ca * dx - sa * dy;
      pts[p][1] = pts[0][1] + sa * dx + ca * dy;
    }
    for (int seg = 0; seg < 2; ++seg) {
      const double x0 = pts[seg][0], y0 = pts[seg][1];
      const double len = std::hypot(pts[seg + 1][0] - x0, pts[seg + 1][1] - y0);
      const double ux = (pts[seg + 1][0] - x0) / len, uy = (pts[seg + 1][1] - y0) / len;
      const Affine2 local_to_seg{ux, uy, -(ux * x0 + uy * y0), -uy, ux, uy * x0 - ux * y0};
      const Affine2 m = local_to_seg * canvas_to_local;
      const float r = radius * (seg == 1 ? 0.85f : 1.f);
      const double pad = r + soft;
      const float flen = static_cast<float>(len);
      ForEachInRect(m, -pad, len + pad, -pad, pad, width, height, [&](size_t idx, float x, float y) {
        if (layers.transmit[idx] < kCovered) return;
        const float tx = x < 0.f ? 0.f : (x > flen ? flen : x);
        // Segments taper towards their tip.
        const float rt = r * (1.f - 0.35f * tx / flen);
        const float d = std::sqrt((x - tx) * (x - tx) + y * y) - rt;
        const float cover = Smoothstep(soft, -soft, d);
        if (cover <= 0.f) return;
        const float alpha = 0.85f * cover;  // hairy, a little see-through
        const float shade = 0.75f + 0.25f * Clamp01(1.f - (y * y) / (rt * rt));
        Under(&layers.color[idx], &layers.transmit[idx], albedo * shade, alpha);
        Accumulate(layers.heat, idx, cover);
      });
    }
  }
}

void BeeColony::RenderBody(const Bee& b, const Affine2& canvas_to_local, float px_local, int width, int height,
                           const BeeLayers& layers) const {
  const Shape& sh = shape_;
  const float soft = std::max(0.12f, 0.8f * px_local);
  const float soft_wing = std::max(0.05f, 0.8f * px_local);
  const float base = b.brightness;
  const bool in_cell = b.in_cell;
  const float abd_cx = static_cast<float>(sh.abdomen.cx), abd_a = static_cast<float>(sh.abdomen.a),
              abd_b = static_cast<float>(sh.abdomen.b), taper = static_cast<float>(sh.taper);
  const float abd_front = abd_cx + abd_a, segment = 2.f * abd_a / 6.f;
  const float tho_cx = static_cast<float>(sh.thorax.cx), tho_ia = static_cast<float>(1 / sh.thorax.a),
              tho_ib = static_cast<float>(1 / sh.thorax.b);
  const float head_cx = static_cast<float>(sh.head.cx), head_ia = static_cast<float>(1 / sh.head.a),
              head_ib = static_cast<float>(1 / sh.head.b);
  const float eye_cx = static_cast<float>(sh.eye.cx), eye_cy = static_cast<float>(sh.eye.cy),
              eye_ia = static_cast<float>(1 / sh.eye.a), eye_ib = static_cast<float>(1 / sh.eye.b);
  // In a cell only the abdomen shows, and so does its shadow.
  const Ellipse bound = in_cell ? Ellipse{sh.abdomen.cx, 0, sh.abdomen.a + 1.2, sh.abdomen.b * 1.05 + 1.2} : sh.bound;
  const Ellipse shadow = in_cell ? Ellipse{sh.abdomen.cx + 0.25, 0.25, sh.abdomen.a, sh.abdomen.b} : sh.shadow;
  const float sh_cx = static_cast<float>(shadow.cx), sh_cy = static_cast<float>(shadow.cy),
              sh_ia = static_cast<float>(1 / shadow.a), sh_ib = static_cast<float>(1 / shadow.b);
  const float bd_cx = static_cast<float>(bound.cx), bd_ia = static_cast<float>(1 / bound.a),
              bd_ib = static_cast<float>(1 / bound.b);
  // Wings: axis from the base backwards and outwards.
  float wcx[2], wcy[2], wdx[2], wdy[2];
  for (int w = 0; w < 2; ++w) {
    const double side = w == 0 ? 1.0 : -1.0;
    const double dx = std::cos(sh.wing_angle), dy = -side * std::sin(sh.wing_angle);
    wdx[w] = static_cast<float>(dx);
    wdy[w] = static_cast<float>(dy);
    wcx[w] = static_cast<float>(sh.wing_base_x - sh.wing_a * dx);
    wcy[w] = static_cast<float>(side * sh.wing_base_y - sh.wing_a * dy);
  }
  const float wing_ia = static_cast<float>(1 / sh.wing_a), wing_ib = static_cast<float>(1 / sh.wing_b);
  const float wing_b = static_cast<float>(sh.wing_b);
  const float vein_mm = std::max(0.05f, px_local);
  const float inv_vein = 1.f / std::max(0.06f, 1.2f * px_local);
  const float wing_alpha = b.wing_alpha;

  ForEachInRect(canvas_to_local, bound.cx - bound.a, bound.cx + bound.a, -bound.b, bound.b, width, height,
                [&](size_t idx, float x, float y) {
    const float bx = (x - bd_cx) * bd_ia, by = y * bd_ib;
    if (bx * bx + by * by >= 1.f || layers.transmit[idx] < kCovered) return;
    float nr2;
    const float shadow_sd = EllipseSd(x - sh_cx, y - sh_cy, sh_ia, sh_ib, &nr2);
    const float alpha_shadow = Smoothstep(kShadowSoftMm, -kShadowSoftMm, shadow_sd);
    // Abdomen: an egg, wider towards the thorax.
    const float dxa = x - abd_cx;
    const float ta = dxa / abd_a;
    const float b_eff = abd_b * (1.f + taper * (ta < -1.f ? -1.f : (ta > 1.f ? 1.f : ta)));
    float nr2a;
    const float alpha_a = Smoothstep(soft, -soft, EllipseSd(dxa, y, 1.f / abd_a, 1.f / b_eff, &nr2a));
    float alpha_t = 0.f, alpha_h = 0.f, nr2t = 1.f, nr2h = 1.f;
    float alpha_w[2] = {0.f, 0.f}, vein_w[2] = {0.f, 0.f}, cover_w[2] = {0.f, 0.f};
    if (!in_cell) {
      alpha_t = Smoothstep(soft, -soft, EllipseSd(x - tho_cx, y, tho_ia, tho_ib, &nr2t));
      alpha_h = Smoothstep(soft, -soft, EllipseSd(x - head_cx, y, head_ia, head_ib, &nr2h));
      for (int w = 0; w < 2; ++w) {
        const float ex = x - wcx[w], ey = y - wcy[w];
        const float along = ex * wdx[w] + ey * wdy[w], across = -ex * wdy[w] + ey * wdx[w];
        float nr2w;
        const float sd = EllipseSd(along, across, wing_ia, wing_ib, &nr2w);
        const float inside = Smoothstep(soft_wing, -soft_wing, sd);
        if (inside <= 0.f) continue;
        // Veins: a dark margin and three longitudinal veins in the front two thirds.
        const float margin = Smoothstep(-vein_mm - soft_wing, -soft_wing, sd);
        float vein = 0.f;
        const float front = Smoothstep(-0.55f, -0.2f, along * wing_ia);
        if (front > 0.f) {
          const float fan = 1.f - 0.35f * along * wing_ia;
          for (float k : {-0.45f, 0.f, 0.45f}) {
            const float dv = (across - k * wing_b * fan * (w == 0 ? 1.f : -1.f)) * inv_vein;
            vein = std::max(vein, front * Clamp01(1.f - dv * dv));
          }
        }
        vein = std::max(vein, margin);
        alpha_w[w] = wing_alpha * inside * (1.f + 0.4f * vein);
        vein_w[w] = vein;
        cover_w[w] = inside;
      }
    }
    float* color = &layers.color[idx];
    float* transmit = &layers.transmit[idx];
    if (alpha_w[0] > 0.f || alpha_w[1] > 0.f) {
      const float wing = 0.56f * (1.f + 0.10f * wing_tex_(x + b.tex_ox, y + b.tex_oy));
      Under(color, transmit, wing * (1.f - 0.25f * vein_w[1]), alpha_w[1]);
      Under(color, transmit, wing * (1.f - 0.25f * vein_w[0]), alpha_w[0]);
    }
    const float alpha_body = std::max(alpha_a, std::max(alpha_t, alpha_h));
    if (alpha_body > 0.f) {
      const float hair = hair_(x + b.tex_ox, y + b.tex_oy);
      float sum = 0.f, weight = 0.f;
      if (alpha_a > 0.f) {
        const float shade = std::sqrt(Clamp01(1.f - nr2a));
        const float yn = y / b_eff;
        const float u = (abd_front - x) / segment - 0.35f * yn * yn;
        // Tergites: a narrow light hair band at the front of each, dark behind.
        const float band = Smoothstep(0.45f, 0.9f, 0.5f + 0.5f * std::cos(6.2831853f * (u - 0.2f)));
        const float gloss = shade * shade * shade * shade * shade * shade;
        const float v = base * (0.45f + 0.65f * shade) * (1.f - b.stripe * (1.f - band)) * (1.f + 0.12f * hair) +
                        0.08f * gloss;
        sum += alpha_a * v;
        weight += alpha_a;
      }
      if (alpha_t > 0.f) {
        const float shade = std::sqrt(Clamp01(1.f - nr2t));
        const float v = base * 1.08f * (0.5f + 0.6f * shade) * (1.f + 0.12f * hair);
        sum += alpha_t * v;
        weight += alpha_t;
      }
      if (alpha_h > 0.f) {
        const float shade = std::sqrt(Clamp01(1.f - nr2h));
        float eye_nr2;
        const float eye = std::max(
            Smoothstep(soft, -soft, EllipseSd(x - eye_cx, y - eye_cy, eye_ia, eye_ib, &eye_nr2)),
            Smoothstep(soft, -soft, EllipseSd(x - eye_cx, y + eye_cy, eye_ia, eye_ib, &eye_nr2)));
        const float v = base * 0.72f * (0.55f + 0.5f * shade) * (1.f + 0.1f * hair) * (1.f - 0.28f * eye);
        sum += alpha_h * v;
        weight += alpha_h;
      }
      Under(color, transmit, sum / weight, alpha_body);
    }
    // The shadow darkens whatever lies below this bee.
    *transmit *= 1.f - kShadowStrength * alpha_shadow;
    // Confidence is about the pixel belonging to a bee, not about its opacity:
    // a translucent wing is bee too.
    Accumulate(layers.heat, idx, 1.f - (1.f - alpha_body) * (1.f - cover_w[0]) * (1.f - cover_w[1]));
  });
}

}  // namespace combwatch::sim::detail
