// Plain-text numeric tables: rows of numbers separated by white space or commas, '#' comments,
// an optional header line of names. The format of point lists (`x y X Y Z`) and CSV exports.
#pragma once

#include <string>
#include <string_view>
#include <vector>

namespace chutelab {

struct NumericTable {
  std::vector<std::string> header;  // column names if the file had a header line
  std::vector<std::vector<double>> rows;
};

// Whether nan and inf may stand in the table (a field export's invalid vectors) or not (points
// given to a camera).
enum class TableValues { kAny, kFinite };

// Throws InputError naming the file and line for a non-number (a non-finite one under
// kFinite), or for a row with fewer than `min_columns` values (or a column count that differs
// from the first row's). Only a first line made of names alone is a header: "x 0.2y 3" is a
// data row with a typo. A UTF-8 byte-order mark at the start is skipped.
NumericTable ReadNumericTable(const std::string& path, std::size_t min_columns = 1,
                              TableValues values = TableValues::kAny);

// Writes `header` (comma-separated) then one line per row with `precision` significant digits.
void WriteCsv(const std::string& path, const std::vector<std::string>& header,
              const std::vector<std::vector<double>>& rows, int precision = 9);

// `text` as one line of a list (the inputs of a product's provenance, a report's table): a
// backslash, a line break or another control character written as a C escape ("\\", "\n",
// "\x1b"), so a file name holding a newline cannot pass for two names. Printable text, spaces
// and UTF-8 are kept.
std::string EscapeLine(std::string_view text);

}  // namespace chutelab
