#include "diagnostics/outcomes.h"

namespace combwatch {

}  // namespace combwatch
