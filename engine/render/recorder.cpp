#include "render/recorder.h"

#include <unistd.h>

#include <atomic>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "core/atomic_file.h"
#include "core/error.h"

namespace iwm::render {

struct VideoRecorder::Impl {
  cv::VideoWriter writer;
};

namespace {
std::atomic<int> tmp_counter{0};
}

VideoRecorder::VideoRecorder(const std::string& path, double fps, int quality)
    : impl_(std::make_unique<Impl>()), path_(path), fps_(fps), quality_(quality) {
  IWM_CHECK(!path.empty(), "iwm.render.recorder: path is empty");
  IWM_CHECK(std::isfinite(fps) && fps > 0 && fps <= 1000,
            "iwm.render.recorder: fps must be in (0, 1000] (got ", fps, ")");
  IWM_CHECK(quality >= 1 && quality <= 100, "iwm.render.recorder: quality must be in 1..100 (got ",
            quality, ")");
  const std::filesystem::path p(path);
  if (p.has_parent_path()) MakeDirs(p.parent_path().string());
  // The temporary keeps the .avi extension: OpenCV picks the container from it.
  tmp_path_ = path + ".tmp." + std::to_string(getpid()) + "." +
              std::to_string(tmp_counter.fetch_add(1)) + ".avi";
}

VideoRecorder::~VideoRecorder() {
  try {
    Close();
  } catch (...) {
  }
}

void VideoRecorder::Add(const Image8& frame) {
  IWM_CHECK(!closed_, "iwm.render.recorder:add: the recorder for '", path_, "' is closed");
  IWM_CHECK(
      frame.width > 0 && frame.height > 0 && (frame.channels == 1 || frame.channels == 3) &&
          frame.data.size() == static_cast<size_t>(frame.width) * frame.height * frame.channels,
      "iwm.render.recorder:add: frame is empty or inconsistent");
  if (frames_ == 0) {
    width_ = frame.width;
    height_ = frame.height;
    const bool ok = impl_->writer.open(tmp_path_, cv::CAP_OPENCV_MJPEG,
                                       cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), fps_,
                                       cv::Size(width_, height_), true);
    IWM_CHECK(ok, "iwm.render.recorder: cannot open '", tmp_path_, "' for MJPG writing");
    impl_->writer.set(cv::VIDEOWRITER_PROP_QUALITY, quality_);
  }
  IWM_CHECK(frame.width == width_ && frame.height == height_, "iwm.render.recorder:add: frame is ",
            frame.width, "x", frame.height, " (expected ", width_, "x", height_,
            " like the first frame)");
  cv::Mat m(frame.height, frame.width, frame.channels == 1 ? CV_8UC1 : CV_8UC3,
            const_cast<uint8_t*>(frame.data.data()));
  if (frame.channels == 1) {
    cv::Mat bgr;
    cv::cvtColor(m, bgr, cv::COLOR_GRAY2BGR);
    impl_->writer.write(bgr);
  } else {
    impl_->writer.write(m);
  }
  ++frames_;
}

int VideoRecorder::Close() {
  if (closed_) return frames_;
  closed_ = true;
  if (frames_ == 0) return 0;  // nothing written, no file
  impl_->writer.release();
  std::error_code ec;
  std::filesystem::rename(tmp_path_, path_, ec);
  IWM_CHECK(!ec, "iwm.render.recorder: cannot rename '", tmp_path_, "' to '", path_, "' (",
            ec.message(), ")");
  return frames_;
}

}  // namespace iwm::render
