// Writing generated pages: the one escaper of text for HTML, of JSON for a
// <script> element, and the placeholder filler of the page templates (the
// mosaic viewer, the scan report).
#pragma once

#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

namespace combwatch {

inline std::string EscapeHtml(const std::string& text) {
  std::string out;
  out.reserve(text.size());
  for (const char c : text) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      case '\'': out += "&#39;"; break;
      default: out += c;
    }
  }
  return out;
}

// JSON inside <script type="application/json">: ASCII only, and no "<", so
// that no "</script>" in a value can end the element.
inline std::string ScriptSafeJson(const nlohmann::json& j) {
  std::string out;
  for (const char c : j.dump(-1, ' ', /*ensure_ascii=*/true)) {
    if (c == '<') {
      out += "\\u003c";
    } else {
      out += c;
    }
  }
  return out;
}

// The template with each "@NAME@" of `values` replaced by its text, in one
// pass (a replacement is never searched again); any other '@' stays.
inline std::string FillTemplate(const std::string& page, const std::vector<std::pair<std::string, std::string>>& values) {
  std::string out;
  size_t pos = 0;
  while (true) {
    const size_t at = page.find('@', pos);
    if (at == std::string::npos) break;
    out.append(page, pos, at - pos);
    bool replaced = false;
    for (const auto& [name, text] : values) {
      if (page.compare(at, name.size(), name) == 0) {
        out += text;
        pos = at + name.size();
        replaced = true;
        break;
      }
    }
    if (!replaced) {
      out += '@';
      pos = at + 1;
    }
  }
  out.append(page, pos, std::string::npos);
  return out;
}

}  // namespace combwatch
