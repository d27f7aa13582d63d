// The bee colony: population, trajectories and rendering (internal to sim/).
//
// Bees live in world mm. Each has a home; a walking bee follows a Catmull-Rom
// path through random knots in a disk around its home (one knot every few
// seconds, keyed by hash(seed, bee, knot)), so its position and heading
// (along the velocity) are smooth, deterministic functions of time that can be
// evaluated at any time without integrating. Still bees keep one pose; a few
// of them sit head-first in a cell and show only the abdomen. Clustered bees
// are packed into a few dense disks where they lie on top of each other.
//
// A bee is drawn in its own frame (x forward, y to the side, mm at scale 1):
// legs and antennae as thin capsules, a soft shadow, striped abdomen, hairy
// thorax, head with eyes, two translucent wings. Edges are smoothsteps at
// least ~1 px wide, textures are band-limited and move with the bee.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "core/affine.h"
#include "sim/comb.h"
#include "sim/noise.h"
#include "sim/sim.h"

namespace combwatch::sim::detail {

struct Bee {
  double home_x = 0, home_y = 0;  // mm
  double wander_mm = 0;           // radius of the knot disk; 0 = sits still
  double knot_s = 4;              // time between knots
  double phase = 0;               // knot phase offset
  double heading0 = 0;            // heading of a still bee, rad
  float scale = 1, brightness = 0.37f, stripe = 0.4f, wing_alpha = 0.45f, depth = 0;
  double tex_ox = 0, tex_oy = 0;  // texture offset, mm
  uint64_t key = 0;
  bool in_cell = false;
  bool clustered = false;
  std::array<float, 8> limb_angle = {};  // six legs and two antennae, rad
};

// Front-to-back compositing buffers, one value per canvas pixel: the bees
// drawn so far (top first) add `color` and leave `transmit` of what lies
// below visible; the final pixel is color + transmit * comb. Pixels already
// covered (transmit ~ 0) are skipped, so a multi-layer cluster costs about
// one layer. heat (may be null) accumulates the bee confidence
// 1 - prod(1 - alpha), shadows excluded.
struct BeeLayers {
  float* color = nullptr;
  float* transmit = nullptr;
  float* heat = nullptr;
};

struct BeeState {
  const Bee* bee = nullptr;
  double x_mm = 0, y_mm = 0;
  double heading = 0;  // rad, direction of the head in world (x right, y down)
};

class BeeColony {
 public:
  BeeColony(const BeeOptions& options, uint64_t seed, const NoiseTable* table, const RectMm& comb, double px_mm);

  size_t size() const { return bees_.size(); }
  BeeState StateAt(size_t i, double t) const;
  // Bees whose drawing may touch `box` (world mm) at time t, top first.
  void Near(const RectMm& box, double t, std::vector<BeeState>* out) const;
  // Composites one bee under the ones already drawn, on a width x height
  // canvas whose pixel (i, j) is the world point canvas_to_mm(i, j).
  void Render(const BeeState& state, const Affine2& canvas_to_mm, int width, int height, const BeeLayers& layers) const;
  // Mean confidence-weighted area of one bee, mm^2 (what `coverage` counts).
  double bee_area_mm2() const { return bee_area_mm2_; }

 private:
  struct Ellipse {
    double cx = 0, cy = 0, a = 1, b = 1;
  };
  struct Shape {
    Ellipse head, eye, thorax, abdomen, shadow, bound;
    double taper = 0.18;
    double wing_base_x = 0, wing_base_y = 0, wing_a = 1, wing_b = 1, wing_angle = 0;
    std::array<std::array<double, 6>, 8> limbs = {};  // (x0, y0, x1, y1, x2, y2) for y > 0, mirrored
    double leg_radius = 0.17, antenna_radius = 0.1;
    double reach = 0;                       // radius that holds every part, mm at scale 1
  };

  void Place(const BeeOptions& options, const RectMm& comb);
  void RenderLimbs(const Bee& bee, const Affine2& canvas_to_local, float px_local, int width, int height,
                   const BeeLayers& layers) const;
  void RenderBody(const Bee& bee, const Affine2& canvas_to_local, float px_local, int width, int height,
                  const BeeLayers& layers) const;

  uint64_t seed_;
  const NoiseTable* table_;
  RectMm comb_;
  double px_mm_;
  Shape shape_;
  Fbm hair_, wing_tex_;
  std::vector<Bee> bees_;
  double max_wander_mm_ = 0;
  double max_scale_ = 1.12;
  // Buckets of homes.
  double grid_mm_ = 10;
  int grid_w_ = 1, grid_h_ = 1;
  std::vector<std::vector<uint32_t>> grid_;
  double bee_area_mm2_ = 0;
};

}  // namespace combwatch::sim::detail
