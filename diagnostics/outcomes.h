// Outcome vocabularies shared by the exporter, the history and the daemon:
// the label values of combwatch_scans_total{outcome} and
// combwatch_mapping_jobs_total{outcome}, and the history's outcome column.
#pragma once

#include <string>

#include "core/enum_names.h"

namespace combwatch {

// complete: stopped normally; interrupted: ended by SIGTERM / inactivity
// timeout / a lost device and kept as .partial; failed: nothing usable.
enum class ScanOutcome { kComplete, kInterrupted, kFailed };
inline constexpr EnumName<ScanOutcome> kScanOutcomeNames[] = {
    {ScanOutcome::kComplete, "complete"}, {ScanOutcome::kInterrupted, "interrupted"},
    {ScanOutcome::kFailed, "failed"}};
constexpr std::span<const EnumName<ScanOutcome>> EnumNames(ScanOutcome) { return kScanOutcomeNames; }
inline const char* ScanOutcomeName(ScanOutcome v) { return NameOf(v); }
inline bool ParseScanOutcome(const std::string& name, ScanOutcome* out) { return ParseEnum(name, out); }

enum class MappingOutcome { kDone, kFailed };
inline constexpr EnumName<MappingOutcome> kMappingOutcomeNames[] = {
    {MappingOutcome::kDone, "done"}, {MappingOutcome::kFailed, "failed"}};
constexpr std::span<const EnumName<MappingOutcome>> EnumNames(MappingOutcome) { return kMappingOutcomeNames; }
inline const char* MappingOutcomeName(MappingOutcome v) { return NameOf(v); }

}  // namespace combwatch
