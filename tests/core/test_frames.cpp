// Frame lists and '#' patterns (shaft/core/frames.h).
#include <gtest/gtest.h>

#include "shaft/core/error.h"
#include "shaft/core/frames.h"

namespace {

std::string error_of(const std::string& spec) {
  try {
    shaft::parse_frames(spec);
  } catch (const shaft::InputError& e) {
    return e.what();
  }
  return "(accepted)";
}

TEST(Frames, ParsesSinglesRangesListsAndSteps) {
  EXPECT_EQ(shaft::parse_frames("12"), (std::vector<int64_t>{12}));
  EXPECT_EQ(shaft::parse_frames("1-4"), (std::vector<int64_t>{1, 2, 3, 4}));
  EXPECT_EQ(shaft::parse_frames("1-3,20"), (std::vector<int64_t>{1, 2, 3, 20}));
  EXPECT_EQ(shaft::parse_frames("0-10x5"), (std::vector<int64_t>{0, 5, 10}));
  EXPECT_EQ(shaft::parse_frames("7,3"), (std::vector<int64_t>{7, 3}));
  EXPECT_EQ(shaft::parse_frames("1-48").size(), 48u);
}

TEST(Frames, RefusesBadLists) {
  EXPECT_NE(error_of("5-1").find("ends before it starts"), std::string::npos);
  EXPECT_NE(error_of("-3").find("--frames"), std::string::npos);
  EXPECT_NE(error_of("1-2000000").find("more than"), std::string::npos);
  EXPECT_NE(error_of("99999999999").find("expected frames"), std::string::npos);
  EXPECT_NE(error_of("").find("empty"), std::string::npos);
  EXPECT_NE(error_of("1,,2").find("item \"\""), std::string::npos);
  EXPECT_NE(error_of("1-5,3").find("listed twice"), std::string::npos);
  EXPECT_NE(error_of("a-b").find("expected"), std::string::npos);
  EXPECT_NE(error_of("1-9x0").find("step"), std::string::npos);
  EXPECT_NE(error_of("1.5").find("expected"), std::string::npos);
}

TEST(Frames, PatternsPadTheFrameNumber) {
  EXPECT_EQ(shaft::frame_path("dust.####.vdb", 7), "dust.0007.vdb");
  EXPECT_EQ(shaft::frame_path("dust.##.vdb", 123), "dust.123.vdb");
  EXPECT_EQ(shaft::frame_path("a#b/dust.#.vdb", 5), "a#b/dust.5.vdb");  // only the file name
  EXPECT_EQ(shaft::frame_path("dust.vdb", 5), "dust.vdb");
  EXPECT_THROW(shaft::frame_path("d.##.#.vdb", 5), shaft::InputError);
  EXPECT_TRUE(shaft::has_frame_pattern("out.####.exr"));
  EXPECT_FALSE(shaft::has_frame_pattern("a#/out.exr"));
  EXPECT_THROW(shaft::check_frame_pattern("out.exr", {1, 2}, "-o"), shaft::InputError);
  EXPECT_NO_THROW(shaft::check_frame_pattern("out.exr", {1}, "-o"));
}

}  // namespace
