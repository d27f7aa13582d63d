// Outcome vocabularies shared by the exporter, the history and the daemon:
// the label values of combwatch_scans_total{outcome} and
// combwatch_mapping_jobs_total{outcome}, and the history's outcome column.
#pragma once

#include <string>

namespace combwatch {

// complete: stopped normally; interrupted: ended by SIGTERM / inactivity
// timeout / a lost device and kept as .partial; failed: nothing usable.
enum class ScanOutcome { kComplete, kInterrupted, kFailed };
const char* ScanOutcomeName(ScanOutcome outcome);  // "complete", "interrupted", "failed"
bool ParseScanOutcome(const std::string& name, ScanOutcome* outcome);

enum class MappingOutcome { kDone, kFailed };
const char* MappingOutcomeName(MappingOutcome outcome);  // "done", "failed"

}  // namespace combwatch
