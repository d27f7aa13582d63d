// A minimal parser of the Prometheus text exposition for tests: samples with
// their labels, and lookup by a subset of labels ("le" compared as a number).
#pragma once

#include <cmath>
#include <cstdlib>
#include <limits>
#include <map>
#include <sstream>
#include <string>
#include <vector>

namespace combwatch {

using Labels = std::map<std::string, std::string>;

struct Exposition {
  struct Sample {
    std::string name;
    Labels labels;
    double value = 0;
    std::string line;
  };
  std::vector<Sample> samples;

  static Exposition Parse(const std::string& text) {
    Exposition x;
    std::istringstream in(text);
    std::string line;
    while (std::getline(in, line)) {
      if (line.empty() || line[0] == '#') continue;
      Sample s;
      s.line = line;
      size_t i = line.find_first_of("{ ");
      s.name = line.substr(0, i);
      if (i != std::string::npos && line[i] == '{') {
        ++i;
        while (i < line.size() && line[i] != '}') {
          const size_t eq = line.find('=', i);
          const std::string key = line.substr(i, eq - i);
          std::string value;
          size_t j = eq + 2;  // after ="
          for (; j < line.size() && line[j] != '"'; ++j) {
            if (line[j] == '\\' && j + 1 < line.size()) ++j;
            value += line[j];
          }
          s.labels[key] = value;
          i = j + 1;
          if (i < line.size() && line[i] == ',') ++i;
        }
        ++i;
      }
      std::string rest = line.substr(i);
      const std::string v = rest.substr(rest.find_first_not_of(' '));
      s.value = v.rfind("+Inf", 0) == 0 ? std::numeric_limits<double>::infinity() : std::strtod(v.c_str(), nullptr);
      x.samples.push_back(std::move(s));
    }
    return x;
  }

  static bool Matches(const Sample& s, const std::string& name, const Labels& want) {
    if (s.name != name) return false;
    for (const auto& [k, v] : want) {
      auto it = s.labels.find(k);
      if (it == s.labels.end()) return false;
      if (k == "le") {
        if (std::strtod(it->second.c_str(), nullptr) != std::strtod(v.c_str(), nullptr) && it->second != v) return false;
      } else if (it->second != v) {
        return false;
      }
    }
    return true;
  }

  // The value of the one sample matching; NaN when none or several match.
  double Value(const std::string& name, const Labels& want) const {
    const Sample* found = nullptr;
    for (const Sample& s : samples) {
      if (!Matches(s, name, want)) continue;
      if (found) return std::nan("");
      found = &s;
    }
    return found ? found->value : std::nan("");
  }

  size_t Count(const std::string& name) const {
    size_t n = 0;
    for (const Sample& s : samples) n += s.name == name;
    return n;
  }

  // The combwatch_ sample lines, for before / after comparisons.
  std::string Combwatch() const {
    std::string out;
    for (const Sample& s : samples) {
      if (s.name.rfind("combwatch_", 0) == 0) out += s.line + "\n";
    }
    return out;
  }
};

}  // namespace combwatch
