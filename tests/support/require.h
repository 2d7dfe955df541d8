// What a test needs from outside the build (reference data in ../shared, a tool such as
// chromium): missing, it is a failure under CI (the CI variable set) and a skip elsewhere, so
// a CI run can never count a test that did not run as passed.
#pragma once

#include <gtest/gtest.h>

#include <cstdlib>

#define CHUTELAB_REQUIRE(present, what)                              \
  do {                                                               \
    if (!(present)) {                                                \
      if (std::getenv("CI")) FAIL() << "CI: " << what << " missing"; \
      GTEST_SKIP() << what << " missing";                            \
    }                                                                \
  } while (0)
