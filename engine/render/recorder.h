// VideoRecorder: writes an episode's frames to an AVI/MJPG file with OpenCV's built-in
// writer (cv::CAP_OPENCV_MJPEG, which needs no FFmpeg; native-stack.md section 8).
// Frames are Image8 (grey or BGR); the first frame fixes the size, later frames of another
// size are an error. The file is written to "<path>.tmp.<pid>" and renamed over <path> by
// Close() (also run by the destructor), so a crashed run never leaves a half-written video
// under the final name.
// Owner: render engineer. Threading: one thread at a time.
#pragma once

#include <memory>
#include <string>

#include "render/image_io.h"

namespace iwm::render {

class VideoRecorder {
 public:
  // fps in (0, 1000]; quality 1..100 (MJPEG quality).
  VideoRecorder(const std::string& path, double fps, int quality = 90);
  ~VideoRecorder();
  VideoRecorder(const VideoRecorder&) = delete;
  VideoRecorder& operator=(const VideoRecorder&) = delete;

  void Add(const Image8& frame);
  // Finishes the file and renames it into place. Idempotent. Returns the frame count.
  int Close();
  bool closed() const { return closed_; }
  int frames() const { return frames_; }
  const std::string& path() const { return path_; }

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::string path_, tmp_path_;
  double fps_;
  int quality_;
  int frames_ = 0, width_ = 0, height_ = 0;
  bool closed_ = false;
};

}  // namespace iwm::render
