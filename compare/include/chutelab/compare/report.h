// The report of a comparison: summary.json (every number), figures drawn by
// report_figures.py (Debian's matplotlib) and one self-contained HTML file embedding them.
//
//   WriteReport(result, "report/", {.script = FindReportScript(argv0)});
//   -> report/summary.json, report/figures/fig{2,3,4,5}.png, report/report.html
#pragma once

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "chutelab/compare/compare.h"

namespace chutelab::compare {

nlohmann::json SummaryJson(const CompareResult& result);
void WriteSummaryJson(const CompareResult& result, const std::string& path);

// report_figures.py: $CHUTELAB_REPORT_SCRIPT, then <exe dir>/../share/chutelab/, then
// <exe dir>/../../share/chutelab/, then the source tree. Empty if none exists.
std::string FindReportScript(const std::string& executable_path);

struct ReportOptions {
  std::string script;  // report_figures.py; empty = no figures (the report says so)
  std::string python;  // interpreter; empty = result.options.python
};

struct ReportFiles {
  std::string html, summary;
  std::vector<std::string> figures;
  // Every file a report can hold, relative to out_dir, whether or not this run wrote it: an
  // earlier run's files by these names are not part of this report.
  std::vector<std::string> members;
};

// Writes summary.json, runs the figure script, and writes report.html with the figures
// embedded as base64 PNG. Throws IoError if the script fails (its output is in the message).
ReportFiles WriteReport(const CompareResult& result, const std::string& out_dir,
                        const ReportOptions& options);

// SHA-256 of bytes or a file, as 64 lowercase hex digits.
std::string Sha256Hex(const std::string& bytes);
std::string Sha256OfFile(const std::string& path);
std::string Base64(const std::string& bytes);

}  // namespace chutelab::compare
