// graph_bench: the pose-graph solver's scaling benchmark. A synthetic
// 9000-frame / 30000-edge serpentine graph (sim/fixtures/synthetic_graph.h:
// 20 rows x 450 frames of 1920x1080, 1 % outliers a cell off, odometry with
// tens of px of drift) solved on one thread; prints the solve time and the
// pose error against truth before and after.
//
//   graph_bench [--rows R] [--cols C] [--edges E] [--threads N] [--outliers S] [--noise PX]
//               [--odometry-sigma PX] [--lambda-aff L] [--lambda-rot L]
#include <algorithm>
#include <cstdio>
#include <vector>
#include <cstdlib>
#include <cstring>
#include <string>

#include "sim/fixtures/synthetic_graph.h"
#include "daemon/process/memory.h"

using namespace combwatch;

int main(int argc, char** argv) {
  KeepLargeAllocations();  // as the combwatch binary does
  bench::SyntheticGraphOptions o;
  GraphOptions g;
  for (int a = 1; a + 1 < argc; a += 2) {
    const std::string k = argv[a];
    const char* v = argv[a + 1];
    if (k == "--rows") o.rows = std::atoi(v);
    else if (k == "--cols") o.cols = std::atoi(v);
    else if (k == "--edges") o.max_edges = size_t(std::atol(v));
    else if (k == "--threads") g.threads = std::atoi(v);
    else if (k == "--outliers") o.outlier_share = std::atof(v);
    else if (k == "--noise") o.noise_px = std::atof(v);
    else if (k == "--odometry-sigma") g.odometry_sigma_px = std::atof(v);
    else if (k == "--lambda-aff") g.lambda_aff = std::atof(v);
    else if (k == "--lambda-rot") g.lambda_rot = std::atof(v);
    else {
      std::fprintf(stderr, "graph_bench: unknown option %s\n", k.c_str());
      return 2;
    }
  }
  if (o.rows < 1 || o.cols < 2) {
    std::fprintf(stderr, "graph_bench: --rows must be >= 1 and --cols >= 2\n");
    return 2;
  }
  const bench::SyntheticGraph graph = bench::MakeSyntheticGraph(o);
  size_t outliers = 0;
  for (bool b : graph.outlier) outliers += b;
  auto solved = SolvePoseGraph(graph.odometry, graph.edges, o.width, o.height, g);
  if (!solved.ok()) {
    std::fprintf(stderr, "graph_bench: %s\n", solved.error().message.c_str());
    return 1;
  }
  std::printf("nodes %zu, edges %zu (%zu outliers), threads %d\n", graph.truth.size(), graph.edges.size(), outliers,
              g.threads);
  std::printf("solve %.3f s: %d rounds, %d LM iterations, Huber thresholds", solved->seconds, solved->rounds,
              solved->iterations);
  for (double h : solved->huber_px) std::printf(" %.3f", h);
  std::printf(" px\n");
  {
    std::vector<double> r = solved->edge_residual_px;
    std::sort(r.begin(), r.end());
    std::printf("edge residuals: median %.4f px, p99 %.4f px, max %.4f px; inliers %zu\n", r[r.size() / 2],
                r[r.size() * 99 / 100], r.back(), solved->inliers);
  }
  std::printf("pose RMS vs truth (rel. frame 0): odometry %.3f px, optimised %.3f px\n",
              bench::PoseRmsPx(graph.odometry, graph.truth, o.width, o.height),
              bench::PoseRmsPx(solved->poses, graph.truth, o.width, o.height));
  return 0;
}
