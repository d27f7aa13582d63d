// The mapping job split in two stages, for backends that run the pairwise
// registration in many processes (the Slurm job array, daemon/slurm):
//
//   stage 1, chunk k of size N: registers candidate pairs [k N, min((k+1) N,
//            candidates)) in BuildCandidatePairs's order and writes their
//            results to one chunk file (RunMapChunk);
//   stage 2: reads every chunk file, checks that together they cover each
//            candidate exactly once and come from the same candidate list,
//            and rebuilds the registered MapGraph (MergeChunkFiles), which
//            SolveMapping (map_job.h) turns into the same MapResult the local
//            backend gets: the per-pair results do not depend on the chunk
//            (RegisterCandidatePairs) and the file keeps every double
//            bit for bit (hex floats).
//
// Chunk file `combwatch-map-chunk/1`, text, one record per line, fields
// separated by commas, strings percent-encoded (% , CR LF), doubles as C99
// hex floats (%a):
//   combwatch-map-chunk/1
//   chunk,<k>,<begin>,<end>,<candidates>,<fingerprint hex>
//   stats,<frames prepared>,<prepare seconds>,<wall seconds>
//   pair,<q>,<i>,<j>,<kind>,<registered>,<recovery_tried>,<recovered_by>,
//        <success>,<converged>,<iterations>,<e_grad>,<inlier_share>,
//        <overlap_share>,<changed_share>,<predicted_error_px>,<pixels>,
//        <a>,<b>,<tx>,<c>,<d>,<ty>,<e_grad_odometry>,<occlusion>,
//        <box u0>,<v0>,<u1>,<v1>,<failure>          (one per pair, in order)
//   issue,<line>,<file>,<message>                   (frames that did not load)
//   end,<pairs>
// The file is written to a temporary name in the same folder, flushed to
// disk and renamed: a chunk file that exists is complete (and the `end`
// record says so again).
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>
#include <utility>
#include <vector>

#include "core/mapping/map_graph.h"
#include "core/result.h"
#include "core/scan/scan.h"

namespace combwatch {

inline constexpr const char* kMapChunkFormat = "combwatch-map-chunk/1";

// Number of chunks of chunk_pairs (> 0) candidates; 0 candidates give 0.
size_t ChunkCount(size_t candidates, size_t chunk_pairs);
// [begin, end) of chunk k.
std::pair<size_t, size_t> ChunkRange(size_t chunk, size_t chunk_pairs, size_t candidates);
// "chunk-000007.edges": the name of chunk k's file.
std::string ChunkFileName(size_t chunk);

// FNV-1a over every candidate's (i, j, kind) in order: chunks of one scan
// and options agree on it; a changed scan or option does not.
uint64_t CandidateFingerprint(const MapGraph& graph);

// Stage 1: builds the candidates, registers chunk `chunk` of them and writes
// its chunk file to `path` (atomically). Error on bad options, a chunk
// beyond the last, or a file that cannot be written.
Status RunMapChunk(const Scan& scan, const MappingOptions& options, size_t chunk, size_t chunk_pairs,
                   const std::filesystem::path& path, const MappingProgress& progress = nullptr);

// The chunk file's text for pairs [begin, end) of a graph registered over
// that range; issues from graph.issues[issues_from..] are the chunk's own.
std::string ChunkFileText(const MapGraph& graph, size_t chunk, size_t begin, size_t end, size_t issues_from);


// Stage 2: the graph of BuildCandidatePairs with every pair's result read
// from `files`. Errors name the file and line: a malformed record, a chunk of
// another candidate list (fingerprint, count or pair mismatch), a pair in
// two files, pairs in none (listed as ranges).
Result<MapGraph> MergeChunkFiles(const Scan& scan, const MappingOptions& options,
                                 const std::vector<std::filesystem::path>& files);

}  // namespace combwatch
