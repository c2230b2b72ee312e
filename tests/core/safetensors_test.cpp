#include "core/safetensors.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <vector>

#include "core/atomic_file.h"
#include "core/error.h"
#include "core/half.h"

namespace iwm {
namespace {

std::string Tmp(const std::string& name) {
  MakeDirs(IWM_TEST_TMP);
  return std::string(IWM_TEST_TMP) + "/st_" + name + ".safetensors";
}

uint64_t HeaderLen(const std::string& bytes) {
  uint64_t n = 0;
  for (int i = 0; i < 8; ++i) n |= uint64_t(uint8_t(bytes[i])) << (8 * i);
  return n;
}

std::string WithHeader(const std::string& header, const std::string& data) {
  std::string out(8, '\0');
  const uint64_t n = header.size();
  for (int i = 0; i < 8; ++i) out[i] = char((n >> (8 * i)) & 0xFF);
  return out + header + data;
}

// Expects FromBytes to throw an Error whose message contains `needle`.
void ExpectCorrupt(const std::string& bytes, const std::string& needle) {
  try {
    SafetensorsFile::FromBytes(bytes, "corrupt");
    FAIL() << "accepted a corrupt file; expected error containing '" << needle << "'";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
  }
}

TEST(Safetensors, RoundTripAllDtypes) {
  std::vector<float> f32 = {1.5f, -2.25f, 3.0f, 1e-30f, 7.0f, -0.0f};
  std::vector<uint16_t> f16 = {FloatToHalf(1.0f), FloatToHalf(-0.5f), FloatToHalf(65504.0f)};
  std::vector<int32_t> i32 = {1, -2, 2147483647};
  std::vector<int64_t> i64 = {-1, 1LL << 40};
  std::vector<uint8_t> u8 = {0, 1, 255, 7};
  std::vector<uint16_t> u16 = {0, 65535};
  std::vector<double> f64 = {3.141592653589793};
  TensorMap m;
  m["a.f32"] = {DType::kF32, {2, 3}, f32.data()};
  m["b.f16"] = {DType::kF16, {3}, f16.data()};
  m["c.i32"] = {DType::kI32, {3, 1}, i32.data()};
  m["d.i64"] = {DType::kI64, {2}, i64.data()};
  m["e.u8"] = {DType::kU8, {2, 2}, u8.data()};
  m["f.u16"] = {DType::kU16, {2}, u16.data()};
  m["g.f64"] = {DType::kF64, {}, f64.data()};
  m["h.empty"] = {DType::kF32, {0, 4}, nullptr};
  const std::string p = Tmp("roundtrip");
  SaveSafetensors(p, m, {{"format", "pt"}, {"note", "test"}});
  auto f = SafetensorsFile::Open(p);
  ASSERT_EQ(f->tensors().size(), m.size());
  for (const auto& [name, v] : m) {
    const auto& g = f->Get(name, v.dtype, v.shape);
    ASSERT_EQ(g.nbytes(), v.nbytes());
    if (v.nbytes()) {
      EXPECT_EQ(std::memcmp(g.data, v.data, v.nbytes()), 0) << name;
    }
  }
  EXPECT_EQ(f->metadata().at("format"), "pt");
  EXPECT_EQ(HalfToFloat(static_cast<const uint16_t*>(f->Get("b.f16").data)[2]), 65504.0f);
}

TEST(Safetensors, StandardLayout) {
  std::vector<float> a = {1, 2, 3};
  std::vector<uint8_t> b = {9};
  std::vector<int64_t> c = {5};
  const std::string bytes = EncodeSafetensors({{"a", {DType::kF32, {3}, a.data()}},
                                               {"b", {DType::kU8, {1}, b.data()}},
                                               {"c", {DType::kI64, {1}, c.data()}}});
  const uint64_t n = HeaderLen(bytes);
  EXPECT_EQ((8 + n) % 8, 0u);  // data starts 8-byte aligned
  const auto h = nlohmann::json::parse(bytes.substr(8, n));
  // Larger dtypes first (alignment), then by name, contiguous from 0.
  EXPECT_EQ(h["c"]["data_offsets"], nlohmann::json({0, 8}));
  EXPECT_EQ(h["a"]["data_offsets"], nlohmann::json({8, 20}));
  EXPECT_EQ(h["b"]["data_offsets"], nlohmann::json({20, 21}));
  EXPECT_EQ(h["a"]["dtype"], "F32");
  EXPECT_EQ(h["a"]["shape"], nlohmann::json({3}));
  EXPECT_EQ(bytes.size(), 8 + n + 21);
  float first;
  std::memcpy(&first, bytes.data() + 8 + n + 8, 4);
  EXPECT_EQ(first, 1.0f);  // little-endian float data
}

// A file laid out by hand the way other tools write it (unpadded header, keys in any order).
TEST(Safetensors, LoadsForeignFile) {
  const std::string header =
      R"({"w":{"dtype":"F32","shape":[2],"data_offsets":[0,8]},"__metadata__":{"format":"pt"},"i":{"dtype":"I32","shape":[1],"data_offsets":[8,12]}})";
  float w[2] = {0.5f, -1.0f};
  int32_t i = 42;
  std::string data(reinterpret_cast<char*>(w), 8);
  data.append(reinterpret_cast<char*>(&i), 4);
  auto f = SafetensorsFile::FromBytes(WithHeader(header, data), "foreign");
  EXPECT_EQ(static_cast<const float*>(f->Get("w", DType::kF32, {2}).data)[1], -1.0f);
  EXPECT_EQ(*static_cast<const int32_t*>(f->Get("i").data), 42);
  EXPECT_EQ(f->metadata().at("format"), "pt");
}

TEST(Safetensors, RejectsEveryKindOfCorruptHeader) {
  const std::string data(12, '\0');
  auto h = [](const std::string& body) { return WithHeader(body, std::string(12, '\0')); };
  ExpectCorrupt("abc", "too short");
  {
    std::string b = h(R"({"w":{"dtype":"F32","shape":[3],"data_offsets":[0,12]}})");
    b[0] = char(0xFF);
    b[1] = char(0xFF);
    b[2] = char(0xFF);  // header length far beyond the file
    ExpectCorrupt(b, "truncated header");
  }
  ExpectCorrupt(WithHeader("{not json", data), "not valid JSON");
  ExpectCorrupt(h("[1,2]"), "not a JSON object");
  ExpectCorrupt(h(R"({"w":{"dtype":"F99","shape":[3],"data_offsets":[0,12]}})"), "unknown dtype");
  ExpectCorrupt(h(R"({"w":{"shape":[3],"data_offsets":[0,12]}})"), "dtype");
  ExpectCorrupt(h(R"({"w":{"dtype":"F32","shape":[-3],"data_offsets":[0,12]}})"), "non-negative");
  ExpectCorrupt(h(R"({"w":{"dtype":"F32","shape":[3],"data_offsets":[0,40]}})"), "out of range");
  ExpectCorrupt(h(R"({"w":{"dtype":"F32","shape":[3],"data_offsets":[8,4]}})"), "reversed");
  ExpectCorrupt(h(R"({"w":{"dtype":"F32","shape":[2],"data_offsets":[0,12]}})"),
                "does not match dtype x shape");
  ExpectCorrupt(h(R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]},
                      "b":{"dtype":"F32","shape":[2],"data_offsets":[4,12]}})"),
                "overlaps");
  ExpectCorrupt(h(R"({"a":{"dtype":"F32","shape":[1],"data_offsets":[0,4]},
                      "b":{"dtype":"F32","shape":[1],"data_offsets":[8,12]}})"),
                "gap");
  ExpectCorrupt(h(R"({"a":{"dtype":"F32","shape":[1],"data_offsets":[0,4]}})"), "trailing bytes");
  ExpectCorrupt(h(R"({"a":{"dtype":"F32","shape":[3],"data_offsets":[0]}})"), "data_offsets");
  // Shape products past 64 bits and entries past int64 are named, never wrapped: [2^64-1, 0]
  // read as int64 was [-1, 0], an empty tensor with a negative dimension.
  ExpectCorrupt(h(R"({"a":{"dtype":"F32","shape":[3],"data_offsets":[0,12]},
                      "b":{"dtype":"F32","shape":[18446744073709551615,0],"data_offsets":[12,12]}})"),
                "tensor 'b': shape entries must be non-negative 64-bit integers");
  ExpectCorrupt(
      h(R"({"a":{"dtype":"F64","shape":[4294967296,4294967296,4],"data_offsets":[0,12]}})"),
      "tensor 'a': shape [4294967296,4294967296,4] has too many elements");
  ExpectCorrupt(h(R"({"a":{"dtype":"U8","shape":[4611686018427387904,2],"data_offsets":[0,12]}})"),
                "the element count overflows");
  ExpectCorrupt(
      h(R"({"__metadata__":{"k":1},"a":{"dtype":"F32","shape":[3],"data_offsets":[0,12]}})"),
      "metadata");
}

TEST(Safetensors, WriterRefusesShapesWhoseCountOverflows) {
  // {2^40, 2^40} has 2^80 elements: the int64 product wrapped to 0 and an "empty" tensor of
  // that shape was written without data.
  const int64_t big = int64_t(1) << 40;
  try {
    EncodeSafetensors({{"w", {DType::kF32, {big, big}, nullptr}}});
    FAIL() << "a 2^80-element tensor was encoded";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("save_tensors: tensor 'w': shape [1099511627776,"
                                         "1099511627776] has too many elements"),
              std::string::npos)
        << e.what();
  }
  EXPECT_THROW(SaveSafetensors(Tmp("overflow"), {{"w", {DType::kU8, {big, big, 0}, nullptr}},
                                                 {"v", {DType::kU8, {big, big}, nullptr}}}),
               Error);
  EXPECT_EQ(CheckedByteCount(DType::kF64, {big, big, 0}, "x"), 0u) << "a zero dimension is empty";
  EXPECT_EQ(CheckedByteCount(DType::kF32, {3, 5}, "x"), 60u);
  EXPECT_THROW(CheckedByteCount(DType::kF32, {3, -5}, "x"), Error);
}

TEST(Safetensors, TruncatedFileOnDisk) {
  std::vector<float> a(1000, 1.0f);
  const std::string p = Tmp("trunc");
  SaveSafetensors(p, {{"a", {DType::kF32, {1000}, a.data()}}});
  const std::string full = ReadFile(p);
  for (size_t cut : {size_t(0), size_t(4), size_t(8), full.size() / 2, full.size() - 1}) {
    WriteFileAtomic(p, full.substr(0, cut));
    EXPECT_THROW(SafetensorsFile::Open(p), Error) << "cut at " << cut;
  }
  EXPECT_THROW(SafetensorsFile::Open(std::string(IWM_TEST_TMP) + "/missing.safetensors"), Error);
}

TEST(Safetensors, GetChecksNameDtypeShape) {
  std::vector<float> a = {1, 2};
  auto f =
      SafetensorsFile::FromBytes(EncodeSafetensors({{"a", {DType::kF32, {2}, a.data()}}}), "x");
  EXPECT_THROW(f->Get("b"), Error);
  EXPECT_THROW(f->Get("a", DType::kF16, {2}), Error);
  EXPECT_THROW(f->Get("a", DType::kF32, {1, 2}), Error);
  EXPECT_NO_THROW(f->Get("a", DType::kF32, {2}));
}

TEST(Half, RoundTripAndRounding) {
  for (float v : {0.0f, 1.0f, -2.0f, 0.333251953125f, 65504.0f, 6.103515625e-05f, 5.96e-08f}) {
    EXPECT_EQ(HalfToFloat(FloatToHalf(v)), v == 5.96e-08f ? 5.9604644775390625e-08f : v) << v;
  }
  EXPECT_EQ(FloatToHalf(1e6f), 0x7C00);  // overflow to inf
  EXPECT_TRUE(std::isnan(HalfToFloat(FloatToHalf(NAN))));
  // Every half value survives half -> float -> half.
  for (uint32_t h = 0; h < 0x10000; ++h) {
    if (((h >> 10) & 0x1F) == 0x1F && (h & 0x3FF)) continue;  // NaNs
    ASSERT_EQ(FloatToHalf(HalfToFloat(uint16_t(h))), h) << h;
  }
}

// The array conversions (8 at a time with F16C where the build has it) give the scalar
// functions' bits: every half value, and float bit patterns over the whole range (normal,
// subnormal, overflowing, ties), times a power-of-two scale; a tail shorter than 8 included.
TEST(Half, ArraysMatchTheScalarConversions) {
  std::vector<uint16_t> all(0x10000);
  for (uint32_t h = 0; h < 0x10000; ++h) all[h] = uint16_t(h);
  std::vector<float> f(all.size());
  HalvesToFloats(all.data(), 1.0f, f.data(), f.size());
  for (uint32_t h = 0; h < 0x10000; ++h) {
    if (((h >> 10) & 0x1F) == 0x1F && (h & 0x3FF)) continue;  // NaNs: payloads may differ
    const float want = HalfToFloat(uint16_t(h));
    ASSERT_EQ(std::memcmp(&f[h], &want, 4), 0) << h;
  }
  std::vector<float> x;
  for (uint64_t b = 0; b < (uint64_t{1} << 32); b += 4093) {  // about a million patterns
    uint32_t w = static_cast<uint32_t>(b);
    float v;
    std::memcpy(&v, &w, 4);
    if (!std::isnan(v)) x.push_back(v);
  }
  x.push_back(65520.0f);         // ties to even: rounds up to inf
  x.push_back(65519.99f);        // the largest that rounds to 65504
  x.push_back(2.98023224e-08f);  // half the smallest subnormal: ties to 0
  x.resize(x.size() + 5, 1.5f);  // a tail
  for (float scale : {1.0f, 0.0078125f, 1024.0f}) {
    std::vector<uint16_t> h(x.size());
    FloatsToHalves(x.data(), scale, h.data(), x.size());
    size_t bad = 0;
    for (size_t i = 0; i < x.size(); ++i) bad += h[i] != FloatToHalf(x[i] * scale);
    EXPECT_EQ(bad, 0u) << "scale " << scale;
  }
  // The float16 sum: every pair of a sample of halves.
  std::vector<uint16_t> a, b;
  for (uint32_t i = 0; i < 0x10000; i += 7) {
    for (uint32_t j = 0; j < 0x10000; j += 1531) {
      a.push_back(uint16_t(i));
      b.push_back(uint16_t(j));
    }
  }
  std::vector<uint16_t> sum = b;
  AddHalves(a.data(), sum.data(), sum.size());
  size_t bad = 0;
  for (size_t k = 0; k < a.size(); ++k) {
    const float s = HalfToFloat(a[k]) + HalfToFloat(b[k]);
    if (std::isnan(s)) continue;
    bad += sum[k] != FloatToHalf(s);
  }
  EXPECT_EQ(bad, 0u);
}

}  // namespace
}  // namespace iwm
