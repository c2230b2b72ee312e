#include "render/image_io.h"

#include <algorithm>
#include <cmath>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/atomic_file.h"
#include "core/error.h"

namespace iwm::render {
namespace {

cv::Mat AsMat(const Image8& img) {
  return cv::Mat(img.height, img.width, img.channels == 1 ? CV_8UC1 : CV_8UC3,
                 const_cast<uint8_t*>(img.data.data()));
}

Image8 FromMat(const cv::Mat& m) {
  cv::Mat c = m.isContinuous() ? m : m.clone();
  Image8 out;
  out.width = c.cols;
  out.height = c.rows;
  out.channels = c.channels();
  out.data.assign(c.data, c.data + c.total() * c.elemSize());
  return out;
}

cv::Mat ToBgr(const Image8& img) {
  cv::Mat m = AsMat(img);
  if (img.channels == 3) return m;
  cv::Mat bgr;
  cv::cvtColor(m, bgr, cv::COLOR_GRAY2BGR);
  return bgr;
}

void CheckImage(const DepthImage& img, const char* fname) {
  IWM_CHECK(img.width > 0 && img.height > 0 && img.data.size() == img.size() &&
                img.data.size() == static_cast<size_t>(img.width) * img.height,
            fname, ": depth image is empty or inconsistent (", img.width, "x", img.height, ", ",
            img.data.size(), " values)");
}

void WritePng(const cv::Mat& m, const std::string& path, const char* fname, int compression) {
  std::vector<uchar> bytes;
  bool ok = false;
  try {
    ok = cv::imencode(".png", m, bytes, {cv::IMWRITE_PNG_COMPRESSION, compression});
  } catch (const cv::Exception& e) {
    Fail(fname, ": cannot encode PNG for '", path, "' (", e.what(), ")");
  }
  IWM_CHECK(ok, fname, ": cannot encode PNG for '", path, "'");
  WriteFileAtomic(path,
                  std::string_view(reinterpret_cast<const char*>(bytes.data()), bytes.size()));
}

}  // namespace

DepthStats ComputeStats(const DepthImage& img) {
  DepthStats s;
  double sum = 0;
  for (float z : img.data) {
    if (z == img.invalid_depth || !std::isfinite(z)) continue;
    if (s.valid == 0) s.min = s.max = z;
    s.min = std::min<double>(s.min, z);
    s.max = std::max<double>(s.max, z);
    sum += z;
    ++s.valid;
  }
  if (s.valid) s.mean = sum / s.valid;
  return s;
}

void SaveDepthPng16(const DepthImage& img, const std::string& path) {
  CheckImage(img, "iwm.render.save_depth_png");
  cv::Mat d16(img.height, img.width, CV_16UC1);
  for (int r = 0; r < img.height; ++r) {
    auto* row = d16.ptr<uint16_t>(r);
    for (int c = 0; c < img.width; ++c) {
      const float z = img.at(r, c);
      if (z == img.invalid_depth || !std::isfinite(z) || z <= 0) {
        row[c] = 0;
      } else {
        row[c] = static_cast<uint16_t>(std::min(65535.0, std::round(z * 10000.0)));
      }
    }
  }
  WritePng(d16, path, "iwm.render.save_depth_png", 3);  // fast: episodes write many
}

DepthImage LoadDepthPng16(const std::string& path, float invalid_depth) {
  const std::string bytes = ReadFile(path);
  cv::Mat m;
  try {
    m = cv::imdecode(
        cv::Mat(1, static_cast<int>(bytes.size()), CV_8UC1, const_cast<char*>(bytes.data())),
        cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& e) {
    Fail("iwm.render.load_depth_png: cannot decode '", path, "' (", e.what(), ")");
  }
  IWM_CHECK(!m.empty(), "iwm.render.load_depth_png: '", path, "' is not an image");
  IWM_CHECK(m.type() == CV_16UC1, "iwm.render.load_depth_png: '", path,
            "' is not a 16-bit single-channel PNG (got OpenCV type ", m.type(),
            ", expected CV_16UC1)");
  DepthImage img(m.cols, m.rows, invalid_depth);
  for (int r = 0; r < m.rows; ++r) {
    const auto* row = m.ptr<uint16_t>(r);
    for (int c = 0; c < m.cols; ++c)
      img.data[static_cast<size_t>(r) * m.cols + c] =
          row[c] == 0 ? invalid_depth : static_cast<float>(row[c] / 10000.0);
  }
  return img;
}

Image8 ColorizeDepth(const DepthImage& img, double min_m, double max_m) {
  CheckImage(img, "iwm.render.save_color_png");
  if (!(min_m < max_m)) {
    const DepthStats s = ComputeStats(img);
    min_m = s.min;
    max_m = s.max > s.min ? s.max : s.min + 1e-3;
  }
  cv::Mat grey(img.height, img.width, CV_8UC1);
  cv::Mat invalid(img.height, img.width, CV_8UC1, cv::Scalar(0));
  for (int r = 0; r < img.height; ++r)
    for (int c = 0; c < img.width; ++c) {
      const float z = img.at(r, c);
      if (z == img.invalid_depth || !std::isfinite(z)) {
        invalid.at<uint8_t>(r, c) = 255;
        grey.at<uint8_t>(r, c) = 0;
        continue;
      }
      const double t = std::clamp((z - min_m) / (max_m - min_m), 0.0, 1.0);
      grey.at<uint8_t>(r, c) = static_cast<uint8_t>(std::lround(255.0 * (1.0 - t)));
    }
  cv::Mat colour;
  cv::applyColorMap(grey, colour, cv::COLORMAP_TURBO);
  colour.setTo(cv::Scalar(0, 0, 0), invalid);
  return FromMat(colour);
}

Image8 ShadeDepth(const DepthImage& img, const Intrinsics& k, uint8_t background_grey) {
  CheckImage(img, "iwm.render.shade");
  const int W = img.width, H = img.height;
  Image8 out;
  out.width = W;
  out.height = H;
  out.channels = 3;
  out.data.assign(static_cast<size_t>(W) * H * 3, background_grey);
  const DepthStats s = ComputeStats(img);
  const double span = std::max(s.max - s.min, 1e-6);
  auto valid = [&](int r, int c) {
    if (r < 0 || r >= H || c < 0 || c >= W) return false;
    const float z = img.at(r, c);
    return z != img.invalid_depth && std::isfinite(z);
  };
  auto point = [&](int r, int c) {
    const double z = img.at(r, c);
    return Eigen::Vector3d(z * (c + 0.5 - k.cx) / k.fx, z * (r + 0.5 - k.cy) / k.fy, z);
  };
  const Eigen::Vector3d light = Eigen::Vector3d(-0.4, -0.5, -1.0).normalized();  // towards camera
  for (int r = 0; r < H; ++r)
    for (int c = 0; c < W; ++c) {
      if (!valid(r, c)) continue;
      const Eigen::Vector3d P = point(r, c);
      // One-sided differences towards the closer-in-depth neighbour avoid halos at edges.
      auto diff = [&](int dr, int dc) -> Eigen::Vector3d {
        const bool a = valid(r + dr, c + dc), b = valid(r - dr, c - dc);
        Eigen::Vector3d pa = a ? point(r + dr, c + dc) : P, pb = b ? point(r - dr, c - dc) : P;
        if (a && b) {
          const double ja = std::abs(pa.z() - P.z()), jb = std::abs(P.z() - pb.z());
          if (ja > 4 * jb + 1e-4) pa = P;
          if (jb > 4 * ja + 1e-4) pb = P;
        }
        return pa - pb;
      };
      Eigen::Vector3d n = diff(0, 1).cross(diff(1, 0));
      double shade = 0.6;
      if (n.norm() > 0) {
        n.normalize();
        if (n.dot(P) > 0) n = -n;  // face the camera
        shade = 0.15 + 0.85 * std::max(0.0, n.dot(light));
      }
      const double t = std::clamp((P.z() - s.min) / span, 0.0, 1.0);  // 0 near, 1 far
      const double base = 255.0 * shade;
      uint8_t* px = &out.data[(static_cast<size_t>(r) * W + c) * 3];
      // A faint warm (near) to cool (far) tint keeps depth readable in grey.
      px[0] = static_cast<uint8_t>(std::clamp(base * (0.85 + 0.15 * t), 0.0, 255.0));
      px[1] = static_cast<uint8_t>(std::clamp(base * 0.92, 0.0, 255.0));
      px[2] = static_cast<uint8_t>(std::clamp(base * (1.0 - 0.15 * t), 0.0, 255.0));
    }
  return out;
}

Image8 Upscale(const Image8& img, int factor) {
  IWM_CHECK(factor >= 1 && factor <= 64, "iwm.render: upscale factor must be in 1..64 (got ",
            factor, ")");
  if (factor == 1) return img;
  cv::Mat out;
  cv::resize(AsMat(img), out, cv::Size(img.width * factor, img.height * factor), 0, 0,
             cv::INTER_NEAREST);
  return FromMat(out);
}

Image8 HStack(const Image8& a, const Image8& b) {
  const cv::Mat ma = ToBgr(a), mb = ToBgr(b);
  const int h = std::max(ma.rows, mb.rows);
  cv::Mat out(h, ma.cols + mb.cols, CV_8UC3, cv::Scalar(0, 0, 0));
  ma.copyTo(out(cv::Rect(0, h - ma.rows, ma.cols, ma.rows)));
  mb.copyTo(out(cv::Rect(ma.cols, h - mb.rows, mb.cols, mb.rows)));
  return FromMat(out);
}

Image8 ComposeGrid(const std::vector<Image8>& images, const std::vector<std::string>& labels,
                   int cols, int cell_w, int cell_h, const std::string& title) {
  IWM_CHECK(!images.empty(), "iwm.render.save_grid: no images");
  IWM_CHECK(cols >= 1, "iwm.render.save_grid: cols must be >= 1 (got ", cols, ")");
  IWM_CHECK(cell_w >= 8 && cell_h >= 8 && cell_w <= 4096 && cell_h <= 4096,
            "iwm.render.save_grid: cell size must be in 8..4096 (got ", cell_w, "x", cell_h, ")");
  IWM_CHECK(labels.empty() || labels.size() == images.size(),
            "iwm.render.save_grid: ", labels.size(), " labels for ", images.size(),
            " images (expected as many)");
  const int n = static_cast<int>(images.size());
  const int rows = (n + cols - 1) / cols;
  const int label_h = labels.empty() ? 0 : 16, pad = 4, title_h = title.empty() ? 0 : 24;
  const int W = cols * (cell_w + pad) + pad, H = title_h + rows * (cell_h + label_h + pad) + pad;
  cv::Mat out(H, W, CV_8UC3, cv::Scalar(255, 255, 255));
  if (!title.empty())
    cv::putText(out, title, cv::Point(pad, 17), cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(0, 0, 0),
                1, cv::LINE_AA);
  for (int i = 0; i < n; ++i) {
    const cv::Mat src = ToBgr(images[i]);
    IWM_CHECK(!src.empty(), "iwm.render.save_grid: image ", i + 1, " is empty");
    const double s = std::min(double(cell_w) / src.cols, double(cell_h) / src.rows);
    const int w = std::max(1, int(src.cols * s)), h = std::max(1, int(src.rows * s));
    cv::Mat scaled;
    cv::resize(src, scaled, cv::Size(w, h), 0, 0, s >= 1 ? cv::INTER_NEAREST : cv::INTER_AREA);
    const int x0 = pad + (i % cols) * (cell_w + pad),
              y0 = title_h + pad + (i / cols) * (cell_h + label_h + pad);
    scaled.copyTo(out(cv::Rect(x0 + (cell_w - w) / 2, y0 + (cell_h - h) / 2, w, h)));
    if (!labels.empty())
      cv::putText(out, labels[i], cv::Point(x0 + 2, y0 + cell_h + 12), cv::FONT_HERSHEY_SIMPLEX,
                  0.4, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  }
  return FromMat(out);
}

void PutText(Image8& img, const std::string& text, int x, int y, double scale, uint8_t b, uint8_t g,
             uint8_t r) {
  cv::Mat m = AsMat(img);
  cv::putText(m, text, cv::Point(x, y), cv::FONT_HERSHEY_SIMPLEX, scale, cv::Scalar(b, g, r), 1,
              cv::LINE_AA);
}

void SavePng(const Image8& img, const std::string& path) {
  IWM_CHECK(img.width > 0 && img.height > 0 &&
                img.data.size() == static_cast<size_t>(img.width) * img.height * img.channels,
            "iwm.render: cannot save an empty or inconsistent image to '", path, "'");
  WritePng(AsMat(img), path, "iwm.render.save_png", 9);  // pictures for people: small files
}

}  // namespace iwm::render
