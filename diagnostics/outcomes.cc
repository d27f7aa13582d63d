#include "diagnostics/outcomes.h"

namespace combwatch {

const char* ScanOutcomeName(ScanOutcome outcome) {
  switch (outcome) {
    case ScanOutcome::kComplete: return "complete";
    case ScanOutcome::kInterrupted: return "interrupted";
    case ScanOutcome::kFailed: return "failed";
  }
  return "failed";
}

bool ParseScanOutcome(const std::string& name, ScanOutcome* outcome) {
  for (ScanOutcome o : {ScanOutcome::kComplete, ScanOutcome::kInterrupted, ScanOutcome::kFailed}) {
    if (name == ScanOutcomeName(o)) {
      *outcome = o;
      return true;
    }
  }
  return false;
}

const char* MappingOutcomeName(MappingOutcome outcome) {
  return outcome == MappingOutcome::kDone ? "done" : "failed";
}

}  // namespace combwatch
