// Artificial bee colony (ABC) global search for a pair whose odometry start
// lies outside the KLT's basin (scant overlap, odometry off by a cell or
// more): the scant-overlap method of the bee-colony registration paper.
//
// A food source is a candidate [tx, ty, theta] for T_ij (rotation about the
// centre of frame j, no scale or shear), inside a window of +-window_px
// around the start's translation and +-max_rotation_rad. Employed bees
// perturb one component towards a random other source
// (v = x + phi (x - x_k), phi in [-1, 1]); onlookers pick sources with
// probability from fitness; a source not improved for `abandon_limit` trials
// is replaced by a scout; the best source ever seen is kept (elitism).
// Candidates are scored on a coarse pyramid level with the weighted
// gradient-magnitude error over the overlap (lower is better; candidates with
// too little overlap score worst). The best source seeds the fine KLT; only a
// KLT result that passes the core's criterion is a recovered pair.
//
// What makes the landscape hard, and what is done about it:
//  - Honeycomb is periodic: the pair shifted by one cell is a near-equal
//    minimum (walls match, only cell contents differ). The colony keeps an
//    archive of every scored candidate; the fine KLT is run from the best
//    `klt_starts` candidates that lie at least `distinct_px` apart. When two
//    of them pass the core's criterion at transforms more than `agree_px`
//    apart, the pair is ambiguous and is not recovered (a wrong cell is worse
//    than no edge).
//  - Slivers of overlap match something by chance: candidates whose overlap
//    is below `min_overlap_share` of frame j score worst.
//  - Bees move between rows and lighting shifts between rows: the score is a
//    normalised L1 distance of gradient magnitudes of the contrast-normalised
//    images, weighted by the bee weight maps when the frames carry them; the
//    final decision is the KLT's robust criterion, never the coarse score.
//
// Cost: population * (1 + 2 * cycles) evaluations plus at most one scout per
// cycle (about 2570 with the defaults), then up to klt_starts fine KLT runs
// (docs/abc.md has the measured ms per pair).
//
// Deterministic for a given seed (own generator, no std distributions).
#pragma once

#include <cstdint>
#include <string>

#include "core/affine.h"
#include "core/image/preprocess.h"
#include "core/registration/klt.h"
#include "core/result.h"

namespace combwatch {

struct AbcOptions {
  int population = 50;      // food sources (= employed bees = onlookers)
  int cycles = 25;
  int abandon_limit = 10;   // trials without improvement before a scout replaces a source
  double window_px = 0;     // search half-width around the start (full-res px); 0 = 3 * cell_px
  double cell_px = 0;       // comb cell pitch in pixels (from the pixel size); must be > 0 when window_px is 0
  double max_rotation_rad = 0.02;
  int score_level = -1;     // pyramid level used for scoring; -1 = the coarsest the frames have
  // Gaussian on the score level's gradient magnitudes (level px): widens the
  // basins of the thin comb walls so the colony's samples land in them.
  double score_smooth_px = 2.0;
  uint64_t seed = 1;
  // Candidates whose overlap is below this share of frame j's area score worst.
  double min_overlap_share = 0.05;
  int klt_starts = 3;       // distinct archive minima the fine KLT starts from
  double distinct_px = 0;   // separation of those starts (full-res px); 0 = cell_px / 2 (or window_px / 6)
  double agree_px = 1.0;    // two passing KLT results closer than this (3x3 grid) are the same answer

  bool IsValid(std::string* error) const;
};

struct AbcResult {
  Affine2 best;             // best candidate T_ij found by the colony
  double best_cost = 1.0;   // its score (coarse-level E_grad)
  int evaluations = 0;      // cost evaluations spent
  KltResult klt;            // the accepted fine KLT, else the one started from `best` (klt.success = recovered)
  int klt_runs = 0;         // fine KLT runs spent (<= klt_starts)
  bool ambiguous = false;   // two distinct transforms passed: not recovered (klt.failure says so)
};

// fi, fj prepared with the levels `klt` and scoring use. `start` is the
// (odometry) prediction of T_ij; its linear part is kept, the search is over
// the translation and a rotation about the centre of frame j on top of it.
// An error only for invalid options or frames without the needed levels; a
// pair that cannot be recovered is a value with klt.success false.
Result<AbcResult> AbcRecover(const PreparedFrame& fi, const PreparedFrame& fj, const Affine2& start,
                             const AbcOptions& abc, const KltOptions& klt);

}  // namespace combwatch
