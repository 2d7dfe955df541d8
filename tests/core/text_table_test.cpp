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

// Issue 31, item 12d: a first data row with a typo, or after a byte-order mark, is not a
// header; nan and inf are refused where the caller needs finite values.
TEST(TextTable, ATypoIsNotAHeaderAndNonFiniteValuesAreRefusedWhenAsked) {
  try {
    ReadNumericTable(Write("typo.txt", "0.1 0.2x 0.3\n1 2 3\n"), 3);
    FAIL() << "a typo in the first row was taken as a header";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(":1: '0.2x' is not a number"), std::string::npos)
        << e.what();
  }
  const auto bom = ReadNumericTable(Write("bom.txt",
                                          "\xEF\xBB\xBF"
                                          "1 2 3\n4 5 6\n"),
                                    3);
  ASSERT_EQ(bom.rows.size(), 2u);
  EXPECT_TRUE(bom.header.empty());
  const auto names = ReadNumericTable(Write("names.txt", "\xEF\xBB\xBFx y z\n1 2 3\n"), 3);
  EXPECT_EQ(names.header, (std::vector<std::string>{"x", "y", "z"}));
  const std::string nan = Write("nan.txt", "1 2 3\nnan 5 6\n");
  EXPECT_EQ(ReadNumericTable(nan, 3).rows.size(), 2u);  // a field export may hold nan
  try {
    ReadNumericTable(nan, 3, TableValues::kFinite);
    FAIL() << "nan accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(":2: 'nan' is not a finite number"), std::string::npos)
        << e.what();
  }
  EXPECT_THROW(ReadNumericTable(Write("inf.txt", "1 inf 3\n"), 3, TableValues::kFinite),
               InputError);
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
