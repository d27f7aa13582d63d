// The comb and its wooden frame as a continuous albedo field (internal to sim/).
//
// CombModel gives the NIR reflectance (0..1) at any world point in mm. Cells
// are a pointy-top hexagonal lattice (two vertical walls per cell, rows along
// x), slightly rotated and smoothly warped like a hand-built comb; the nearest
// cell comes from cube rounding of axial coordinates and the wall profile from
// the distance to the cell edge. Per-cell content (empty, egg, pollen, honey,
// nectar, capped honey, capped brood, open brood) is a hash of the cell index
// shaped by a low-frequency "zone" field, so content comes in patches as in a
// real comb. Every edge is a smoothstep at least ~1 px wide and every texture
// is band-limited, so the field sampled at a pose is a smooth function of the
// pose. Outside the comb rectangle (edge meanders a little) is the wooden
// frame, past it the dark hive wall.
#pragma once

#include <cstdint>

#include "sim/noise.h"
#include "sim/sim.h"

namespace combwatch::sim::detail {

struct RectMm {
  double x0 = 0, y0 = 0, x1 = 0, y1 = 0;
  double width() const { return x1 - x0; }
  double height() const { return y1 - y0; }
};

class CombModel {
 public:
  // comb: the comb area in world mm; px_mm: output pixel size (for anti-aliasing).
  CombModel(const CombOptions& options, uint64_t seed, const NoiseTable* table, const RectMm& comb, double px_mm);

  // Albedo of n world points (x_mm + i dx_mm, y_mm + i dy_mm) into out[0..n).
  void RenderRun(double x_mm, double y_mm, double dx_mm, double dy_mm, int n, float* out) const;

  enum CellType : uint8_t { kEmpty, kEgg, kPollen, kHoney, kNectar, kCappedHoney, kCappedBrood, kLarva };

 private:
  struct Cell {
    int64_t q = INT64_MIN, r = 0;
    double cx = 0, cy = 0;  // centre in lattice coordinates, mm
    CellType type = kEmpty;
    float base = 0;          // cell bottom albedo
    float p0 = 0, p1 = 0, p2 = 0;  // type parameters
    float gx = 1, gy = 0;    // a unit direction (larva opening, egg axis)
  };
  struct CellCache;

  void ToLattice(double x, double y, const float* fields, double* lx, double* ly) const;
  void NearestCell(double lx, double ly, int64_t* q, int64_t* r) const;
  void MakeCell(int64_t q, int64_t r, Cell* cell) const;
  float CombAlbedo(double x, double y, const float* fields, float fine, CellCache* cache) const;
  float Interior(const Cell& c, float dx, float dy, float rho, float eo, float ho, float fine, double x,
                 double y) const;
  float Cap(const Cell& c, float rho, float eo, float half, float ho, float fine, double x, double y) const;
  float WoodAlbedo(double x, double y, float fine) const;
  // fine: the fine wax texture at the point (precomputed along the run).
  float Evaluate(double x, double y, float fine, CellCache* cache) const;

  CombOptions options_;
  uint64_t seed_;
  RectMm comb_;
  double px_mm_;
  // Lattice.
  double cell_mm_, inv_cell_mm_, apothem_mm_;
  double cr_, sr_, lattice_ox_, lattice_oy_;
  double warp_amp_mm_;
  // Content thresholds on the zone quantile.
  double t_honey_, t_capped_honey_, t_capped_brood_, t_larva_, t_pollen_;
  float soft_mm_;
  float wall_albedo_;
  // Fields.
  // Smooth fields on a world grid: lattice warp x and y (mm), wall width
  // factor, comb age factor.
  enum { kWarpX, kWarpY, kWallWidth, kAge, kFields };
  FieldGrid<kFields> fields_;
  Fbm fine_, porous_, blob_, zone_, meander_, grain_h_, grain_v_, grain_fine_h_, grain_fine_v_;
};

}  // namespace combwatch::sim::detail
