#include "chutelab/core/text_table.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "chutelab/core/error.h"

namespace chutelab {
namespace {

std::string Write(const std::string& name, const std::string& text) {
  const auto path = (std::filesystem::temp_directory_path() / ("chutelab_tt_" + name)).string();
  std::ofstream(path) << text;
  return path;
}

TEST(TextTable, ReadsWhitespaceCommasCommentsAndHeader) {
  const auto path = Write("a.txt", "# points\nx y X\n1 2 3\n4,5,6 # trailing\n\n7\t8\t9\n");
  const auto table = ReadNumericTable(path, 3);
  EXPECT_EQ(table.header, (std::vector<std::string>{"x", "y", "X"}));
  ASSERT_EQ(table.rows.size(), 3u);
  EXPECT_DOUBLE_EQ(table.rows[1][2], 6);
}

TEST(TextTable, BadRowsNameTheLine) {
  try {
    ReadNumericTable(Write("b.txt", "1 2 3\n4 five 6\n"), 3);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(":2:"), std::string::npos) << e.what();
  }
  EXPECT_THROW(ReadNumericTable(Write("c.txt", "1 2\n"), 3), InputError);
  EXPECT_THROW(ReadNumericTable(Write("d.txt", "1 2 3\n1 2 3 4\n"), 3), InputError);
  EXPECT_THROW(ReadNumericTable("/nonexistent.txt"), InputError);
}

TEST(TextTable, CsvRoundTrip) {
  const auto path = Write("e.csv", "");
  WriteCsv(path, {"x", "y"}, {{1.5, -2}, {3, 4.25}});
  const auto table = ReadNumericTable(path, 2);
  EXPECT_EQ(table.header, (std::vector<std::string>{"x", "y"}));
  EXPECT_DOUBLE_EQ(table.rows[1][1], 4.25);
}

}  // namespace
}  // namespace chutelab
