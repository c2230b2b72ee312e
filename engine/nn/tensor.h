// Tensor: the float32 matrix of the nn layer. Row-major, batch x features; an image batch
// is batch x (C*H*W) with its (C, H, W) recorded beside. Storage is 64-byte aligned and has
// a capacity: Resize within the capacity never allocates, so buffers sized once (tape
// nodes, scratch, planner batches) are reused step after step without touching the heap.
// A view (Tensor::View) reads and writes memory it does not own (a parameter inside a
// ParamStore's flat buffer): it can be reshaped within its size, never grown; a copy of a
// view is an ordinary owning tensor.
// Owner: nn. Threading: a Tensor is a plain value; concurrent reads are fine, writes are
// the owner's business. Units: none (numbers of the network).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace iwm::nn {

// The row-major float32 matrix of every network buffer (tensors, block activations).
using Mat = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using MatMap = Eigen::Map<Mat>;
using ConstMatMap = Eigen::Map<const Mat>;

// Frees a Tensor's storage unless the Tensor is a view.
struct TensorFree {
  bool owned = true;
  void operator()(float* p) const;
};

class Tensor {
 public:
  Tensor() = default;
  Tensor(int64_t rows, int64_t cols);  // zero-filled
  // An image batch of n samples of c x h x w (cols = c*h*w), zero-filled.
  static Tensor Image(int64_t n, int c, int h, int w);
  // rows x cols filled from values (row-major); values.size() must equal rows*cols.
  static Tensor FromVector(int64_t rows, int64_t cols, const std::vector<float>& values);
  // rows x cols over data (not owned; it must outlive the view and hold rows*cols floats).
  static Tensor View(float* data, int64_t rows, int64_t cols);

  Tensor(const Tensor& other);
  Tensor& operator=(const Tensor& other);  // copies, reusing capacity
  Tensor(Tensor&& other) noexcept;
  Tensor& operator=(Tensor&& other);  // into a view: copies (throws if too big)
  ~Tensor() = default;

  int64_t rows() const { return rows_; }
  int64_t cols() const { return cols_; }
  int64_t size() const { return rows_ * cols_; }
  bool empty() const { return size() == 0; }
  int64_t capacity() const { return capacity_; }
  bool is_view() const { return !data_.get_deleter().owned; }

  // Image shape; 0 when the tensor is not an image batch.
  bool is_image() const { return c_ > 0; }
  int channels() const { return c_; }
  int height() const { return h_; }
  int width() const { return w_; }

  // Sets the shape; contents are unspecified. Allocates only when rows*cols exceeds the
  // capacity. Clears the image shape.
  void Resize(int64_t rows, int64_t cols);
  void ResizeImage(int64_t n, int c, int h, int w);
  // Declares the columns to be c x h x w images (c*h*w must equal cols()).
  void SetImageShape(int c, int h, int w);
  // Makes room for n floats without changing the shape.
  void Reserve(int64_t n);

  float* data() { return data_.get(); }
  const float* data() const { return data_.get(); }
  float* row(int64_t r) { return data() + r * cols_; }
  const float* row(int64_t r) const { return data() + r * cols_; }
  float& operator()(int64_t r, int64_t c) { return data_[r * cols_ + c]; }
  float operator()(int64_t r, int64_t c) const { return data_[r * cols_ + c]; }
  float& at(int64_t i) { return data_[i]; }
  float at(int64_t i) const { return data_[i]; }

  MatMap map() { return MatMap(data(), rows_, cols_); }
  ConstMatMap map() const { return ConstMatMap(data(), rows_, cols_); }
  Eigen::Map<Eigen::VectorXf> flat() { return Eigen::Map<Eigen::VectorXf>(data(), size()); }
  Eigen::Map<const Eigen::VectorXf> flat() const {
    return Eigen::Map<const Eigen::VectorXf>(data(), size());
  }

  void SetZero();
  void Fill(float v);
  // Resizes to other's shape (image shape included) and copies its values.
  void CopyFrom(const Tensor& other);
  bool SameShape(const Tensor& other) const { return rows_ == other.rows_ && cols_ == other.cols_; }
  // True if no element is NaN or infinite.
  bool AllFinite() const;
  // "[256, 512]" or "[256, 1x96x96]".
  std::string ShapeString() const;
  std::vector<float> ToVector() const;

 private:
  void Swap(Tensor& o) noexcept;
  using Free = TensorFree;
  std::unique_ptr<float[], Free> data_;
  int64_t rows_ = 0, cols_ = 0, capacity_ = 0;
  int c_ = 0, h_ = 0, w_ = 0;
};

}  // namespace iwm::nn
