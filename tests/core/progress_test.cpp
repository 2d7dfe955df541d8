#include "chutelab/core/progress.h"

#include <gtest/gtest.h>

#include "chutelab/core/error.h"

namespace chutelab {
namespace {

TEST(Progress, CallbackCanStopWork) {
  int calls = 0;
  ProgressCallback stop_at_three = [&](const ProgressEvent& event) {
    ++calls;
    return event.done < 3;
  };
  EXPECT_NO_THROW(ReportProgress(stop_at_three, {"work", 1, 10, {}}));
  EXPECT_THROW(ReportProgress(stop_at_three, {"work", 3, 10, {}}), Cancelled);
  EXPECT_EQ(calls, 2);
  EXPECT_NO_THROW(ReportProgress(ProgressCallback{}, {"work", 1, 10, {}}));
}

TEST(Progress, PrinterNeverAsksToStop) {
  ProgressPrinter printer(/*terminal=*/false, std::chrono::seconds(0));
  auto callback = printer.Callback();
  for (int i = 0; i <= 5; ++i) EXPECT_TRUE(callback({"stage", i, 5, "detail"}));
  printer.Finish();
}

TEST(Check, ThrowsInternalErrorWithExpression) {
  try {
    CHUTELAB_CHECK(1 + 1 == 3, "arithmetic");
    FAIL();
  } catch (const InternalError& e) {
    EXPECT_NE(std::string(e.what()).find("1 + 1 == 3"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("arithmetic"), std::string::npos);
  }
  EXPECT_NO_THROW(CHUTELAB_CHECK(true));
}

}  // namespace
}  // namespace chutelab
