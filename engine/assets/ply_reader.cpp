#include "assets/ply_reader.h"

#include <algorithm>
#include <cctype>
#include <climits>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <sstream>

#include "core/atomic_file.h"
#include "core/error.h"

namespace iwm::assets {
namespace {

enum class Type { kI8, kU8, kI16, kU16, kI32, kU32, kF32, kF64 };
enum class Format { kAscii, kLittle, kBig };

struct Property {
  std::string name;
  bool list = false;
  Type count_type = Type::kU8, type = Type::kF32;
};

struct Element {
  std::string name;
  int64_t count = 0;
  std::vector<Property> props;
};

size_t TypeSize(Type t) {
  switch (t) {
    case Type::kI8:
    case Type::kU8:
      return 1;
    case Type::kI16:
    case Type::kU16:
      return 2;
    case Type::kI32:
    case Type::kU32:
    case Type::kF32:
      return 4;
    case Type::kF64:
      return 8;
  }
  return 1;
}

bool ParseType(const std::string& t, Type* out) {
  static const std::pair<const char*, Type> kNames[] = {
      {"char", Type::kI8},    {"int8", Type::kI8},     {"uchar", Type::kU8},
      {"uint8", Type::kU8},   {"short", Type::kI16},   {"int16", Type::kI16},
      {"ushort", Type::kU16}, {"uint16", Type::kU16},  {"int", Type::kI32},
      {"int32", Type::kI32},  {"uint", Type::kU32},    {"uint32", Type::kU32},
      {"float", Type::kF32},  {"float32", Type::kF32}, {"double", Type::kF64},
      {"float64", Type::kF64}};
  for (const auto& [name, type] : kNames)
    if (t == name) return (*out = type), true;
  return false;
}

// Reads values of the body one by one; running past its end is a named error.
class Body {
 public:
  Body(const std::string& bytes, size_t pos, Format f, const std::string& ctx)
      : b_(bytes), pos_(pos), f_(f), ctx_(ctx) {}

  double Next(Type t) {
    if (f_ == Format::kAscii) return NextText();
    const size_t n = TypeSize(t);
    IWM_CHECK(n <= b_.size() - pos_, ctx_, ": the PLY data ends early at byte ", pos_,
              " (truncated or corrupt)");
    unsigned char raw[8];
    std::memcpy(raw, b_.data() + pos_, n);
    pos_ += n;
    if (f_ == Format::kBig) std::reverse(raw, raw + n);
    switch (t) {
      case Type::kI8:
        return static_cast<int8_t>(raw[0]);
      case Type::kU8:
        return raw[0];
      case Type::kI16: {
        int16_t v;
        std::memcpy(&v, raw, 2);
        return v;
      }
      case Type::kU16: {
        uint16_t v;
        std::memcpy(&v, raw, 2);
        return v;
      }
      case Type::kI32: {
        int32_t v;
        std::memcpy(&v, raw, 4);
        return v;
      }
      case Type::kU32: {
        uint32_t v;
        std::memcpy(&v, raw, 4);
        return v;
      }
      case Type::kF32: {
        float v;
        std::memcpy(&v, raw, 4);
        return v;
      }
      case Type::kF64: {
        double v;
        std::memcpy(&v, raw, 8);
        return v;
      }
    }
    return 0;
  }

  // An integer value (list counts, indices): a number with no fraction, in [lo, hi].
  int64_t NextInt(Type t, int64_t lo, int64_t hi, const char* what) {
    const double v = Next(t);
    IWM_CHECK(std::isfinite(v) && v == std::floor(v) && v >= double(lo) && v <= double(hi), ctx_,
              ": PLY ", what, " ", v, " is out of range (expected an integer in ", lo, "..", hi,
              ")");
    return static_cast<int64_t>(v);
  }

  size_t remaining() const { return b_.size() - pos_; }

 private:
  double NextText() {
    while (pos_ < b_.size() && std::isspace(static_cast<unsigned char>(b_[pos_]))) ++pos_;
    IWM_CHECK(pos_ < b_.size(), ctx_, ": the PLY data ends early (truncated or corrupt)");
    const char* start = b_.c_str() + pos_;
    char* end = nullptr;
    const double v = std::strtod(start, &end);
    IWM_CHECK(end != start, ctx_, ": PLY data at byte ", pos_, " is not a number (got '",
              std::string(start, std::min<size_t>(16, b_.size() - pos_)), "')");
    pos_ += static_cast<size_t>(end - start);
    return v;
  }

  const std::string& b_;
  size_t pos_;
  Format f_;
  const std::string& ctx_;
};

// Header lines up to end_header; returns the offset of the body.
size_t ParseHeader(const std::string& bytes, const std::string& ctx, Format* format,
                   std::vector<Element>* elements) {
  const size_t end = bytes.find("end_header");
  IWM_CHECK(bytes.rfind("ply", 0) == 0, ctx, ": not a PLY file (expected 'ply' first)");
  IWM_CHECK(end != std::string::npos, ctx,
            ": the PLY header has no end_header (truncated or "
            "corrupt)");
  std::istringstream in(bytes.substr(0, end));
  std::string line;
  bool have_format = false;
  while (std::getline(in, line)) {
    std::istringstream words(line);
    std::string key;
    words >> key;
    if (key.empty() || key == "ply" || key == "comment" || key == "obj_info") continue;
    if (key == "format") {
      std::string f, version;
      words >> f >> version;
      IWM_CHECK(f == "ascii" || f == "binary_little_endian" || f == "binary_big_endian", ctx,
                ": PLY format '", f,
                "' (expected ascii, binary_little_endian or "
                "binary_big_endian)");
      *format = f == "ascii"                  ? Format::kAscii
                : f == "binary_little_endian" ? Format::kLittle
                                              : Format::kBig;
      have_format = true;
    } else if (key == "element") {
      Element e;
      std::string count;
      words >> e.name >> count;
      char* stop = nullptr;
      const long long n = std::strtoll(count.c_str(), &stop, 10);
      IWM_CHECK(!count.empty() && *stop == '\0' && n >= 0 && n <= INT_MAX, ctx, ": PLY element '",
                e.name, "' has count '", count, "' (expected an integer in 0..", INT_MAX, ")");
      e.count = n;
      elements->push_back(e);
    } else if (key == "property") {
      IWM_CHECK(!elements->empty(), ctx, ": PLY property before any element");
      Property p;
      std::string t;
      words >> t;
      if (t == "list") {
        std::string ct, it;
        words >> ct >> it;
        IWM_CHECK(ParseType(ct, &p.count_type) && ParseType(it, &p.type), ctx,
                  ": PLY list property has types '", ct, "' and '", it,
                  "' (expected integer "
                  "and scalar type names)");
        p.list = true;
      } else {
        IWM_CHECK(ParseType(t, &p.type), ctx, ": PLY property type '", t, "' is unknown");
      }
      words >> p.name;
      elements->back().props.push_back(p);
    } else {
      Fail(ctx, ": PLY header line '", line.substr(0, 40), "' is not understood");
    }
  }
  IWM_CHECK(have_format, ctx, ": the PLY header has no format line");
  size_t body = end + std::strlen("end_header");
  if (body < bytes.size() && bytes[body] == '\r') ++body;
  if (body < bytes.size() && bytes[body] == '\n') ++body;
  return body;
}

// Counts against the body's size before anything is allocated for them: every value takes
// at least its type's size in binary and two bytes ("0 ") in ASCII.
void CheckCounts(const std::vector<Element>& elements, Format format, size_t body,
                 const std::string& ctx) {
  double need = 0;
  for (const Element& e : elements) {
    double per = 0;
    for (const Property& p : e.props)
      per += format == Format::kAscii ? 2.0 : double(TypeSize(p.list ? p.count_type : p.type));
    need += per * double(e.count);
  }
  IWM_CHECK(need <= double(body), ctx, ": the PLY header's element counts need at least ",
            static_cast<int64_t>(need), " bytes, the file has ", body,
            " after its header (truncated or corrupt)");
}

}  // namespace

void ReadPly(const std::string& path, std::vector<std::array<double, 3>>* vertices,
             std::vector<std::array<int, 3>>* faces) {
  const std::string ctx = "assets.load_mesh: " + path;
  const std::string bytes = ReadFile(path);
  Format format = Format::kAscii;
  std::vector<Element> elements;
  const size_t start = ParseHeader(bytes, ctx, &format, &elements);
  CheckCounts(elements, format, bytes.size() - start, ctx);
  int64_t num_vertices = 0;
  for (const Element& e : elements)
    if (e.name == "vertex") num_vertices = e.count;
  Body body(bytes, start, format, ctx);
  std::vector<int64_t> corners;
  for (const Element& e : elements) {
    const bool is_vertex = e.name == "vertex", is_face = e.name == "face";
    int xyz[3] = {-1, -1, -1};
    for (size_t k = 0; k < e.props.size(); ++k)
      for (int c = 0; c < 3; ++c)
        if (!e.props[k].list && e.props[k].name == std::string(1, char('x' + c))) xyz[c] = int(k);
    IWM_CHECK(!is_vertex || (xyz[0] >= 0 && xyz[1] >= 0 && xyz[2] >= 0), ctx,
              ": the PLY vertex element lacks an x, y or z property");
    if (is_vertex) vertices->reserve(size_t(e.count));
    for (int64_t i = 0; i < e.count; ++i) {
      std::array<double, 3> v{0, 0, 0};
      for (size_t k = 0; k < e.props.size(); ++k) {
        const Property& p = e.props[k];
        if (!p.list) {
          const double x = body.Next(p.type);
          for (int c = 0; c < 3; ++c)
            if (int(k) == xyz[c]) v[c] = x;
          continue;
        }
        const int64_t n = body.NextInt(p.count_type, 0, INT_MAX, "list length");
        IWM_CHECK(uint64_t(n) <= body.remaining(), ctx, ": PLY list of ", n, " values in ", e.name,
                  " ", i, " runs past the end of the file (truncated or corrupt)");
        const bool indices = is_face && (p.name == "vertex_indices" || p.name == "vertex_index");
        corners.clear();
        for (int64_t j = 0; j < n; ++j) {
          if (!indices) {
            body.Next(p.type);
            continue;
          }
          corners.push_back(body.NextInt(p.type, 0, num_vertices - 1, "vertex index"));
        }
        for (size_t j = 2; j < corners.size(); ++j)  // a fan: points and lines are dropped
          faces->push_back({int(corners[0]), int(corners[j - 1]), int(corners[j])});
      }
      if (is_vertex) vertices->push_back(v);
    }
  }
}

}  // namespace iwm::assets
