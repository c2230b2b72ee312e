#include "nn/tensor.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <new>
#include <sstream>
#include <utility>

#include "core/error.h"

namespace iwm::nn {

void TensorFree::operator()(float* p) const {
  if (owned) std::free(p);
}

Tensor::Tensor(int64_t rows, int64_t cols) {
  Resize(rows, cols);
  SetZero();
}

Tensor Tensor::Image(int64_t n, int c, int h, int w) {
  Tensor t;
  t.ResizeImage(n, c, h, w);
  t.SetZero();
  return t;
}

Tensor Tensor::FromVector(int64_t rows, int64_t cols, const std::vector<float>& values) {
  IWM_CHECK(rows >= 0 && cols >= 0 && static_cast<int64_t>(values.size()) == rows * cols,
            "nn.tensor: ", values.size(), " values do not fill a ", rows, " x ", cols,
            " tensor (expected ", rows * cols, ")");
  Tensor t;
  t.Resize(rows, cols);
  if (!values.empty()) std::memcpy(t.data(), values.data(), values.size() * sizeof(float));
  return t;
}

Tensor Tensor::View(float* data, int64_t rows, int64_t cols) {
  Tensor t;
  t.data_ = std::unique_ptr<float[], Free>(data, Free{false});
  t.rows_ = rows;
  t.cols_ = cols;
  t.capacity_ = rows * cols;
  return t;
}

Tensor::Tensor(const Tensor& other) { CopyFrom(other); }

Tensor& Tensor::operator=(const Tensor& other) {
  if (this != &other) CopyFrom(other);
  return *this;
}

Tensor::Tensor(Tensor&& o) noexcept { Swap(o); }

Tensor& Tensor::operator=(Tensor&& o) {
  if (this == &o) return *this;
  if (is_view()) {
    CopyFrom(o);  // a view keeps its memory: assigning to it writes the values there
  } else {
    Swap(o);  // o takes the old storage (freed with o)
  }
  return *this;
}

void Tensor::Swap(Tensor& o) noexcept {
  std::swap(data_, o.data_);
  std::swap(rows_, o.rows_);
  std::swap(cols_, o.cols_);
  std::swap(capacity_, o.capacity_);
  std::swap(c_, o.c_);
  std::swap(h_, o.h_);
  std::swap(w_, o.w_);
}

void Tensor::Reserve(int64_t n) {
  if (n <= capacity_) return;
  IWM_CHECK(!is_view(), "nn.tensor: a view of ", capacity_, " floats cannot grow to ", n);
  // Round up to a whole cache line; aligned_alloc needs a multiple of the alignment.
  const int64_t cap = (n + 15) / 16 * 16;
  void* p = std::aligned_alloc(64, static_cast<size_t>(cap) * sizeof(float));
  if (p == nullptr) throw std::bad_alloc();
  std::unique_ptr<float[], Free> fresh(static_cast<float*>(p));
  if (data_ && size() > 0) std::memcpy(fresh.get(), data_.get(), size() * sizeof(float));
  data_ = std::move(fresh);
  capacity_ = cap;
}

void Tensor::Resize(int64_t rows, int64_t cols) {
  IWM_CHECK(rows >= 0 && cols >= 0, "nn.tensor: negative shape (got ", rows, " x ", cols, ")");
  if (rows * cols > capacity_) {
    IWM_CHECK(!is_view(), "nn.tensor: a view of ", capacity_, " floats cannot grow to ",
              rows * cols);
    data_.reset();
    capacity_ = 0;
    rows_ = cols_ = 0;
    Reserve(rows * cols);
  }
  rows_ = rows;
  cols_ = cols;
  c_ = h_ = w_ = 0;
}

void Tensor::ResizeImage(int64_t n, int c, int h, int w) {
  IWM_CHECK(c > 0 && h > 0 && w > 0, "nn.tensor: image shape must be positive (got ", c, "x", h,
            "x", w, ")");
  Resize(n, static_cast<int64_t>(c) * h * w);
  c_ = c;
  h_ = h;
  w_ = w;
}

void Tensor::SetImageShape(int c, int h, int w) {
  IWM_CHECK(c > 0 && h > 0 && w > 0 && static_cast<int64_t>(c) * h * w == cols_,
            "nn.tensor: image shape ", c, "x", h, "x", w, " does not match ", cols_,
            " columns (expected c*h*w = cols)");
  c_ = c;
  h_ = h;
  w_ = w;
}

void Tensor::SetZero() {
  if (size() > 0) std::memset(data(), 0, size() * sizeof(float));
}

void Tensor::Fill(float v) { std::fill(data(), data() + size(), v); }

void Tensor::CopyFrom(const Tensor& other) {
  Resize(other.rows_, other.cols_);
  c_ = other.c_;
  h_ = other.h_;
  w_ = other.w_;
  if (size() > 0) std::memcpy(data(), other.data(), size() * sizeof(float));
}

bool Tensor::AllFinite() const {
  return std::all_of(data(), data() + size(), [](float x) { return std::isfinite(x); });
}

std::string Tensor::ShapeString() const {
  std::ostringstream os;
  os << "[" << rows_ << ", ";
  if (is_image()) {
    os << c_ << "x" << h_ << "x" << w_;
  } else {
    os << cols_;
  }
  os << "]";
  return os.str();
}

std::vector<float> Tensor::ToVector() const { return std::vector<float>(data(), data() + size()); }

}  // namespace iwm::nn
