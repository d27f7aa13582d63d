// LoadReplayFaults: the faults file of `combwatchd --replay-faults`.
#include "drivers/replay/replay.h"

#include <algorithm>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/io/json_file.h"

namespace combwatch::drivers {

Result<ReplayFaults> LoadReplayFaults(const std::filesystem::path& path) {
  auto read = ReadJsonFile(path);
  if (!read.ok()) return read.error();
  const nlohmann::json& j = *read;
  if (!j.is_object()) return Error{path.string() + ": expected a JSON object"};
  ReplayFaults f;
  auto ints = [&](const char* key, std::vector<int64_t>* out) -> Status {
    if (!j.contains(key)) return Status::Ok();
    if (!j[key].is_array()) return Error{path.string() + ": " + key + " must be an array of frame/report numbers"};
    for (const auto& v : j[key]) {
      if (!v.is_number_integer() || v.get<int64_t>() < 0) return Error{path.string() + ": " + key + ": expected integers >= 0"};
      out->push_back(v.get<int64_t>());
    }
    return Status::Ok();
  };
  for (auto [key, out] : {std::pair{"drop_frames", &f.drop_frames}, std::pair{"wrong_size_frames", &f.wrong_size_frames},
                          std::pair{"duplicate_timestamps", &f.duplicate_timestamps},
                          std::pair{"out_of_order", &f.out_of_order}}) {
    if (Status st = ints(key, out); !st) return st.error();
  }
  try {
    for (const auto& d : j.value("disconnects", nlohmann::json::array()))
      f.disconnects.push_back({d.at("before_frame").get<int64_t>(), d.value("grab_errors", 1)});
    for (const auto& g : j.value("position_gaps", nlohmann::json::array()))
      f.position_gaps.push_back({g.at("first").get<int64_t>(), g.at("count").get<int64_t>()});
    for (const auto& c : j.value("clock_jumps", nlohmann::json::array())) {
      const std::string clocks = c.value("clocks", std::string("both"));
      if (clocks != "both" && clocks != "frames" && clocks != "positions")
        return Error{path.string() + ": clock_jumps: clocks must be \"both\", \"frames\" or \"positions\""};
      f.clock_jumps.push_back({c.at("at_frame").get<int64_t>(), c.at("step_ms").get<int64_t>(), clocks != "positions",
                               clocks != "frames"});
    }
    for (const auto& e : j.value("can_errors", nlohmann::json::array()))
      f.can_errors.push_back({e.at("before_report").get<int64_t>(), e.value("class", std::string("bus_off")),
                              e.value("count", 1)});
  } catch (const nlohmann::json::exception& e) {
    return Error{path.string() + ": disconnects / position_gaps / clock_jumps / can_errors: " + e.what()};
  }
  for (const auto& [key, value] : j.items()) {
    static const std::vector<std::string> known = {"drop_frames",  "wrong_size_frames", "duplicate_timestamps",
                                                   "out_of_order", "disconnects",       "position_gaps",
                                                   "clock_jumps",  "can_errors"};
    if (std::find(known.begin(), known.end(), key) == known.end()) return Error{path.string() + ": unknown key " + key};
  }
  std::string why;
  if (!f.IsValid(&why)) return Error{path.string() + ": " + why};
  return f;
}

}  // namespace combwatch::drivers
