#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <thread>

#include "core/error.h"
#include "core/json.h"
#include "core/pose.h"
#include "core/progress.h"

namespace iwm {
namespace {

TEST(Error, CheckFormatsMessage) {
  try {
    const int got = 3;
    IWM_CHECK(got == 4, "thing: bad count (got ", got, ", expected 4)");
    FAIL();
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(), "thing: bad count (got 3, expected 4)");
  }
}

TEST(Pose, AxisAngleRoundTripAndComposition) {
  const Eigen::Vector3d aa(0.3, -0.2, 0.9);
  EXPECT_NEAR((QuatToAxisAngle(AxisAngleToQuat(aa)) - aa).norm(), 0.0, 1e-12);
  EXPECT_NEAR(QuatToAxisAngle(AxisAngleToQuat(Eigen::Vector3d(1e-14, 0, 0))).norm(), 1e-14, 1e-15);
  Pose a(Eigen::Vector3d(1, 2, 3), AxisAngleToQuat(Eigen::Vector3d(0, 0, M_PI / 2)));
  const Eigen::Vector3d x(1, 0, 0);
  EXPECT_NEAR(((a * x) - Eigen::Vector3d(1, 3, 3)).norm(), 0, 1e-12);
  const Pose id = a * a.Inverse();
  EXPECT_NEAR(id.p.norm(), 0, 1e-12);
  EXPECT_NEAR(QuatAngle(id.q, Eigen::Quaterniond::Identity()), 0, 1e-7);
  // URDF rpy: roll about X first, then pitch about Y, then yaw about Z (fixed axes).
  const Eigen::Quaterniond q = QuatFromRpy(M_PI / 2, 0, M_PI / 2);
  EXPECT_NEAR((q * Eigen::Vector3d(0, 1, 0) - Eigen::Vector3d(0, 0, 1)).norm(), 0, 1e-12);
}

TEST(Progress, LineHasCountRateAndEta) {
  Progress p(200, "train", false);
  p.Update(50, "loss 0.1");
  const std::string line = p.Line();
  EXPECT_NE(line.find("train"), std::string::npos);
  EXPECT_NE(line.find("50/200"), std::string::npos);
  EXPECT_NE(line.find("25.0%"), std::string::npos);
  EXPECT_NE(line.find("/s"), std::string::npos);
  EXPECT_NE(line.find("ETA"), std::string::npos);
  EXPECT_NE(line.find("loss 0.1"), std::string::npos);
  EXPECT_EQ(FormatDuration(3725), "1:02:05");
  EXPECT_EQ(FormatDuration(65), "1:05");
  EXPECT_THROW(Progress(-1, "x"), Error);
}

TEST(Progress, LogsALineNowAndThenWhenNotATerminal) {
  ::setenv("IWM_PROGRESS_SECONDS", "0.5", 1);  // wide enough for a loaded host
  testing::internal::CaptureStderr();
  {
    Progress p(100, "evaluate", false);
    p.Update(10);  // too soon after the start: quiet
    std::this_thread::sleep_for(std::chrono::milliseconds(700));
    p.Update(20, "ok");  // the interval has passed: one log line
    p.Update(30);        // too soon again
    p.Finish();
  }
  const std::string out = testing::internal::GetCapturedStderr();
  ::unsetenv("IWM_PROGRESS_SECONDS");
  EXPECT_EQ(out.find('\r'), std::string::npos) << "no terminal control in a log: " << out;
  EXPECT_NE(out.find("evaluate  20/100"), std::string::npos) << out;
  EXPECT_EQ(out.find("10/100"), std::string::npos) << out;
  EXPECT_EQ(std::count(out.begin(), out.end(), '\n'), 2)
      << "the interval line and the summary: " << out;
  EXPECT_LT(out.find("20/100"), out.find("30/100")) << "the summary comes last: " << out;
}

TEST(Json, FileRoundTripAndErrors) {
  const std::string p = std::string(IWM_TEST_TMP) + "/j.json";
  WriteJsonFile(p, Json{{"a", 1}, {"b", {1, 2}}});
  EXPECT_EQ(ReadJsonFile(p)["b"][1], 2);
  WriteJsonFile(p, Json());
  std::string bad = std::string(IWM_TEST_TMP) + "/bad.json";
  std::FILE* f = std::fopen(bad.c_str(), "w");
  std::fputs("{oops", f);
  std::fclose(f);
  try {
    ReadJsonFile(bad);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("bad.json"), std::string::npos);
  }
}

}  // namespace
}  // namespace iwm
