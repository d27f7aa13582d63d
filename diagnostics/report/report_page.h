// The report page's HTML, CSS and script (one template; report.cc fills in
// the title and the data).
#pragma once

#include <string>

namespace combwatch {

// The whole index.html. `data_json` is ReportData() already made safe for a
// <script> element; the page loads uplot/uPlot.iife.min.js and
// uplot/uPlot.min.css from beside it and nothing else.
std::string ReportPageHtml(const std::string& title, const std::string& data_json);

}  // namespace combwatch
