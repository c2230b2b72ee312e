// Fuzz-style tests of the core readers (issue 18): safetensors and JSON, fed truncated,
// bit-flipped and oversized variants of a valid input (tests/fuzz_variants.h). Each must load
// or throw iwm::Error, never crash or throw anything else.
#include <gtest/gtest.h>

#include <cstring>

#include "../fuzz_variants.h"
#include "core/json.h"
#include "core/safetensors.h"

namespace iwm {
namespace {

// Opens the bytes and reads every byte of every tensor (out-of-range views would show under
// the address sanitizer).
void LoadTensors(const std::string& bytes) {
  auto f = SafetensorsFile::FromBytes(bytes, "fuzz.safetensors");
  uint64_t sum = 0;
  for (const auto& [name, v] : f->tensors()) {
    const auto* p = static_cast<const unsigned char*>(v.data);
    for (size_t i = 0; i < v.nbytes(); ++i) sum += p[i];
  }
  EXPECT_GE(sum, 0u);
}

std::string ValidTensors() {
  std::vector<float> w(24);
  for (size_t i = 0; i < w.size(); ++i) w[i] = 0.25f * float(i);
  std::vector<int64_t> idx = {3, -1, 7};
  std::vector<uint8_t> mask = {1, 0, 1, 1, 0};
  std::vector<uint16_t> half = {0x3C00, 0xC000};
  TensorMap t;
  t["layer.weight"] = {DType::kF32, {4, 6}, w.data()};
  t["index"] = {DType::kI64, {3}, idx.data()};
  t["mask"] = {DType::kBool, {5}, mask.data()};
  t["half"] = {DType::kF16, {2, 1}, half.data()};
  t["empty"] = {DType::kF32, {0, 3}, nullptr};
  return EncodeSafetensors(t, {{"format", "pt"}, {"note", "fuzz"}});
}

std::string WithHeader(const std::string& header, const std::string& data) {
  std::string out(8, '\0');
  for (int i = 0; i < 8; ++i) out[i] = char((uint64_t(header.size()) >> (8 * i)) & 0xFF);
  return out + header + data;
}

TEST(ReaderFuzz, Safetensors) {
  const std::string valid = ValidTensors();
  const fuzz::Outcome o = fuzz::Run(LoadTensors, valid, 400, 1);
  EXPECT_GT(o.errors, 0);
  // Oversized counts: header lengths past the file and past 2^63, offsets past 2^64, shapes
  // whose products overflow, one entry past int64.
  std::string len = valid;
  for (uint64_t n : {uint64_t(1) << 40, ~uint64_t(0), uint64_t(1) << 63, uint64_t(100) << 20}) {
    for (int i = 0; i < 8; ++i) len[i] = char((n >> (8 * i)) & 0xFF);
    fuzz::ExpectNamedError(LoadTensors, len, "load_tensors: 'fuzz.safetensors'",
                           "header length " + std::to_string(n));
  }
  const std::string data(16, '\0');
  const std::vector<std::pair<std::string, std::string>> headers = {
      {R"({"a":{"dtype":"F32","shape":[4],"data_offsets":[0,18446744073709551615]}})",
       "out of range"},
      {R"({"a":{"dtype":"F32","shape":[4],"data_offsets":[18446744073709551600,16]}})", "reversed"},
      {R"({"a":{"dtype":"F64","shape":[4294967296,4294967296,2],"data_offsets":[0,16]}})",
       "the element count overflows"},
      {R"({"a":{"dtype":"U8","shape":[9223372036854775808,0],"data_offsets":[0,16]}})",
       "non-negative 64-bit integers"},
      {R"({"a":{"dtype":"U8","shape":[1e300],"data_offsets":[0,16]}})", "non-negative"},
      {R"({"a":{"dtype":"U8","shape":[16],"data_offsets":[0,16.5]}})", "data_offsets"},
  };
  for (const auto& [h, needle] : headers)
    fuzz::ExpectNamedError(LoadTensors, WithHeader(h, data), needle, h);
}

void LoadJson(const std::string& bytes) { ParseJson(bytes, "iwm.json.decode", "fuzz.json"); }

TEST(ReaderFuzz, Json) {
  const std::string valid =
      R"({"format": "insertionwm.tdmpc2", "version": 1, "steps": [1, 2.5, -3e-7, 1e308],)"
      R"( "nested": {"a": [true, false, null, {"b": "x\u00e9\n\"q\""}]}, "empty": [], "o": {}})";
  const fuzz::Outcome o = fuzz::Run(LoadJson, valid, 400, 2);
  EXPECT_GT(o.errors, 0);
  // Oversized: nesting far past the limit, numbers past double, a very long number.
  fuzz::ExpectNamedError(LoadJson, std::string(100000, '['), "nests arrays and objects too deeply",
                         "100000 open brackets");
  fuzz::ExpectNamedError(LoadJson, std::string(5000, '{') + "\"a\":1",
                         "nests arrays and objects too deeply", "5000 open braces");
  fuzz::Outcome big;
  fuzz::Expect(LoadJson, "[1e999, -1e999]", "numbers past double", &big);
  std::string digits(100002, '9'), text(1 << 20, 'x');
  digits.front() = '[';
  digits.back() = ']';
  text.front() = text.back() = '"';
  fuzz::Expect(LoadJson, digits, "a 100000-digit number", &big);
  fuzz::Expect(LoadJson, text, "a 1 MB string", &big);
  fuzz::Expect(LoadJson, std::string(512, '[') + std::string(512, ']'), "nesting at the limit",
               &big);
  EXPECT_EQ(big.loaded + big.errors, 4);
}

}  // namespace
}  // namespace iwm
