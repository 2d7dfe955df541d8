#include "chutelab/core/text_table.h"

#include <fmt/format.h>

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "chutelab/core/error.h"
#include "chutelab/core/output.h"

namespace chutelab {

NumericTable ReadNumericTable(const std::string& path, std::size_t min_columns,
                              TableValues values) {
  if (!std::filesystem::exists(path)) throw InputError(path + ": file not found");
  std::ifstream in(path);
  if (!in) throw InputError(path + ": cannot open");
  NumericTable table;
  std::string line;
  int line_number = 0;
  while (std::getline(in, line)) {
    ++line_number;
    if (line_number == 1 && line.rfind("\xEF\xBB\xBF", 0) == 0) line.erase(0, 3);
    if (const auto hash = line.find('#'); hash != std::string::npos) line.erase(hash);
    for (char& c : line) {
      if (c == ',' || c == ';' || c == '\t' || c == '\r') c = ' ';
    }
    std::istringstream fields(line);
    std::vector<std::string> tokens;
    for (std::string token; fields >> token;) tokens.push_back(token);
    if (tokens.empty()) continue;
    std::vector<double> row;
    std::size_t numbers = 0;
    const std::string* bad = nullptr;
    for (const auto& token : tokens) {
      char* end = nullptr;
      errno = 0;
      const double value = std::strtod(token.c_str(), &end);
      if (end != token.c_str() + token.size() || errno == ERANGE) {
        if (!bad) bad = &token;
        continue;
      }
      ++numbers;
      if (values == TableValues::kFinite && !std::isfinite(value)) {
        throw InputError(
            fmt::format("{}:{}: '{}' is not a finite number", path, line_number, token));
      }
      row.push_back(value);
    }
    if (bad) {
      if (numbers == 0 && table.rows.empty() && table.header.empty()) {
        table.header = tokens;  // a header line of column names
        continue;
      }
      throw InputError(
          fmt::format("{}:{}: '{}' is not a number in '{}'", path, line_number, *bad, line));
    }
    if (row.size() < min_columns) {
      throw InputError(fmt::format("{}:{}: expected at least {} values, found {}", path,
                                   line_number, min_columns, row.size()));
    }
    if (!table.rows.empty() && row.size() != table.rows.front().size()) {
      throw InputError(fmt::format("{}:{}: {} values where earlier rows have {}", path, line_number,
                                   row.size(), table.rows.front().size()));
    }
    table.rows.push_back(std::move(row));
  }
  return table;
}

void WriteCsv(const std::string& path, const std::vector<std::string>& header,
              const std::vector<std::vector<double>>& rows, int precision) {
  AtomicFile target(path);
  std::ofstream out(target.temp_path());
  if (!out) throw IoError(path + ": cannot write");
  for (std::size_t i = 0; i < header.size(); ++i) out << (i ? "," : "") << header[i];
  out << "\n";
  for (const auto& row : rows) {
    for (std::size_t i = 0; i < row.size(); ++i) {
      out << (i ? "," : "") << fmt::format("{:.{}g}", row[i], precision);
    }
    out << "\n";
  }
  out.close();
  if (!out) throw IoError(path + ": write failed");
  target.Commit();
}

std::string EscapeLine(std::string_view text) {
  std::string out;
  out.reserve(text.size());
  for (const char ch : text) {
    const auto byte = static_cast<unsigned char>(ch);
    if (ch == '\\') {
      out += "\\\\";
    } else if (ch == '\n') {
      out += "\\n";
    } else if (ch == '\r') {
      out += "\\r";
    } else if (ch == '\t') {
      out += "\\t";
    } else if (byte < 0x20 || byte == 0x7f) {
      out += fmt::format("\\x{:02x}", byte);
    } else {
      out += ch;
    }
  }
  return out;
}

}  // namespace chutelab
