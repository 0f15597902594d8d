// Progress lines in a log file (not a terminal): plain lines, a line per step, elapsed and
// remaining time; cancellation through the shared flag.
#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>
#include <thread>

#include "shaft/core/error.h"
#include "shaft/core/progress.h"
#include "tool_runner.h"

namespace {

TEST(Progress, LogFileGetsPlainLinesEveryStep) {
  const std::string dir = shaft_test::scratch_dir("progress");
  const std::string path = dir + "/log.txt";
  std::FILE* f = std::fopen(path.c_str(), "w");
  ASSERT_TRUE(f);
  {
    shaft::StreamProgress p(f, false, 25);
    p.begin("baking", 100);
    std::this_thread::sleep_for(std::chrono::milliseconds(600));  // short phases stay silent
    for (int i = 0; i < 100; ++i) p.advance(1);
    p.end();
  }
  std::fclose(f);
  const std::string log = shaft_test::slurp(path);
  EXPECT_EQ(log.find('\r'), std::string::npos) << log;
  EXPECT_NE(log.find("baking:  25%"), std::string::npos) << log;
  EXPECT_NE(log.find("baking: 100%"), std::string::npos) << log;
  EXPECT_NE(log.find("remaining"), std::string::npos) << log;
  EXPECT_LE(shaft_test::line_count(log), 6) << log;  // one line per 25 %, not per call
}

TEST(Progress, ShortPhasesPrintNothing) {
  const std::string path = shaft_test::scratch_dir("progress-short") + "/log.txt";
  std::FILE* f = std::fopen(path.c_str(), "w");
  {
    shaft::StreamProgress p(f);
    p.begin("baking", 10);
    p.advance(10);
    p.end();
  }
  std::fclose(f);
  EXPECT_EQ(shaft_test::slurp(path), "");
}

TEST(Progress, CancelRequestThrowsCancelled) {
  shaft::reset_cancel();
  EXPECT_NO_THROW(shaft::null_progress().check_cancel());
  shaft::request_cancel();
  EXPECT_THROW(shaft::null_progress().check_cancel(), shaft::Cancelled);
  shaft::reset_cancel();
}

TEST(Progress, Durations) {
  EXPECT_EQ(shaft::format_duration(1.25), "1.2 s");
  EXPECT_EQ(shaft::format_duration(125), "2 min 05 s");
  EXPECT_EQ(shaft::format_bytes(3 * 1024 * 1024), "3.0 MiB");
}

}  // namespace
