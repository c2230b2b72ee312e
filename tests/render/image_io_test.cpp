// PNG writers and the MJPG episode recorder.
#include "render/image_io.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>

#include "core/atomic_file.h"
#include "core/error.h"
#include "render/recorder.h"
#include "test_scenes.h"

namespace iwm::render {
namespace {

std::string Tmp(const std::string& name) {
  const std::string dir = std::string(IWM_TEST_TMP) + "/render";
  MakeDirs(dir);
  return dir + "/" + name;
}

DepthImage Rendered() {
  const DepthCamera cam(testing::TestConfig());
  DepthImage img(96, 96, 0.0f);
  cam.RenderFromCamera(testing::ClutterScene(), Pose(), img.data);
  return img;
}

TEST(DepthPng, RoundTripsAtTenthOfAMillimetre) {
  const DepthImage img = Rendered();
  const std::string path = Tmp("depth16.png");
  SaveDepthPng16(img, path);
  const cv::Mat raw = cv::imread(path, cv::IMREAD_UNCHANGED);
  ASSERT_EQ(raw.type(), CV_16UC1);
  const DepthImage back = LoadDepthPng16(path);
  ASSERT_EQ(back.width, 96);
  size_t invalid = 0;
  for (size_t i = 0; i < img.size(); ++i) {
    if (img.data[i] == 0.0f) {
      ++invalid;
      EXPECT_EQ(back.data[i], 0.0f);
      EXPECT_EQ(raw.at<uint16_t>(i / 96, i % 96), 0);
    } else {
      EXPECT_NEAR(back.data[i], img.data[i], 0.5e-4 + 1e-7);
    }
  }
  const DepthStats s = ComputeStats(img);
  EXPECT_EQ(s.valid + invalid, img.size());
  EXPECT_GT(s.valid, 1000u);
}

TEST(DepthPng, BadFilesAreNamedErrors) {
  EXPECT_THROW(LoadDepthPng16(Tmp("missing.png")), Error);
  const std::string grey = Tmp("grey8.png");
  SavePng(ColorizeDepth(Rendered()), grey);
  try {
    LoadDepthPng16(grey);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("16-bit"), std::string::npos) << e.what();
  }
  const std::string junk = Tmp("junk.png");
  WriteFileAtomic(junk, "not a png");
  EXPECT_THROW(LoadDepthPng16(junk), Error);
}

TEST(ColourPng, NearIsRedAndInvalidIsBlack) {
  DepthImage img(4, 1, 0.0f);
  img.data = {0.2f, 0.5f, 0.8f, 0.0f};
  const Image8 c = ColorizeDepth(img, 0.2, 0.8);
  ASSERT_EQ(c.channels, 3);
  const uint8_t* near = &c.data[0];
  const uint8_t* far = &c.data[6];
  EXPECT_GT(near[2], near[0]);  // red over blue
  EXPECT_GT(far[0], far[2]);
  EXPECT_EQ(c.data[9] + c.data[10] + c.data[11], 0);
  const Image8 shaded = ShadeDepth(Rendered(), testing::TestConfig().intrinsics);
  EXPECT_EQ(shaded.width, 96);
  const std::string p = Tmp("grid.png");
  SavePng(ComposeGrid({shaded, c}, {"00001", "00002"}, 2, 96, 96, "title"), p);
  EXPECT_FALSE(cv::imread(p).empty());
}

TEST(Recorder, WritesAnMjpgAviThatReadsBack) {
  const std::string path = Tmp("episode.avi");
  std::filesystem::remove(path);
  const DepthCamera cam(testing::TestConfig());
  {
    VideoRecorder rec(path, 30.0);
    for (int f = 0; f < 12; ++f) {
      DepthImage img(96, 96, 0.0f);
      cam.RenderFromCamera(testing::ClutterScene(0.002 * f), Pose(), img.data);
      const Image8 a = Upscale(ColorizeDepth(img, 0.2, 0.6), 2);
      rec.Add(HStack(a, a));
    }
    EXPECT_FALSE(std::filesystem::exists(path));  // only the temporary until Close
    EXPECT_EQ(rec.Close(), 12);
    Image8 wrong;
    wrong.width = wrong.height = 8;
    wrong.data.assign(8 * 8 * 3, 0);
    EXPECT_THROW(rec.Add(wrong), Error);  // closed
  }
  cv::VideoCapture cap(path, cv::CAP_OPENCV_MJPEG);
  ASSERT_TRUE(cap.isOpened());
  int frames = 0;
  cv::Mat m;
  while (cap.read(m)) {
    EXPECT_EQ(m.cols, 384);
    EXPECT_EQ(m.rows, 192);
    ++frames;
  }
  EXPECT_EQ(frames, 12);
  EXPECT_THROW(VideoRecorder(path, 0.0), Error);
}

}  // namespace
}  // namespace iwm::render
