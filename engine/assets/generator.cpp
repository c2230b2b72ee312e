#include "assets/generator.h"

#include <unistd.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <map>

#include "assets/assembly_io.h"
#include "assets/mesh_validate.h"
#include "assets/polygon.h"
#include "core/atomic_file.h"
#include "core/error.h"
#include "core/log.h"
#include "core/progress.h"
#include "core/rng.h"
#include "core/thread_pool.h"

namespace iwm::assets {
namespace {

using poly::P2;
using poly::Polygon;
constexpr const char* kFn = "assets.generate";
constexpr double kMm = 0.001;

double Quant(double x, double step = 1e-5) { return std::nearbyint(x / step) * step; }

// Indexed mesh with exact welding: the same (x, y, z) bits give the same vertex.
class MeshBuilder {
 public:
  int V(double x, double y, double z) {
    const std::array<double, 3> k{x, y, z};
    auto [it, inserted] = index_.emplace(k, static_cast<int>(verts_.size()));
    if (inserted) verts_.push_back(k);
    return it->second;
  }
  void T(int a, int b, int c) { tris_.push_back({a, b, c}); }
  // Horizontal face over outer minus holes at height z, normal +z (up) or -z.
  void Cap(const Polygon& outer, const std::vector<Polygon>& holes, double z, bool up) {
    std::vector<P2> pts(outer.begin(), outer.end());
    for (const Polygon& h : holes) pts.insert(pts.end(), h.begin(), h.end());
    for (const poly::Tri& t : poly::Triangulate(outer, holes)) {
      const int a = V(pts[t[0]].x, pts[t[0]].y, z), b = V(pts[t[1]].x, pts[t[1]].y, z),
                c = V(pts[t[2]].x, pts[t[2]].y, z);
      if (up)
        T(a, b, c);
      else
        T(a, c, b);
    }
  }
  // Vertical wall along a CCW ring from z0 to z1; outward = material inside the ring.
  void Wall(const Polygon& p, double z0, double z1, bool outward) { Band(p, z0, p, z1, outward); }
  // Ruled band between two rings with matching vertices (bottom ring at z0, top at z1).
  void Band(const Polygon& lo, double z0, const Polygon& hi, double z1, bool outward) {
    const size_t n = lo.size();
    for (size_t i = 0; i < n; ++i) {
      const size_t j = (i + 1) % n;
      const int a0 = V(lo[i].x, lo[i].y, z0), b0 = V(lo[j].x, lo[j].y, z0);
      const int a1 = V(hi[i].x, hi[i].y, z1), b1 = V(hi[j].x, hi[j].y, z1);
      if (outward) {
        T(a0, b0, b1);
        T(a0, b1, a1);
      } else {
        T(a0, b1, b0);
        T(a0, a1, b1);
      }
    }
  }
  TriMesh Finish(const std::string& name) const {
    TriMesh m;
    m.name = name;
    m.vertices.resize(verts_.size(), 3);
    for (size_t i = 0; i < verts_.size(); ++i)
      for (int k = 0; k < 3; ++k) m.vertices(i, k) = verts_[i][k];
    m.faces.resize(tris_.size(), 3);
    for (size_t i = 0; i < tris_.size(); ++i)
      for (int k = 0; k < 3; ++k) m.faces(i, k) = tris_[i][k];
    return m;
  }

 private:
  std::map<std::array<double, 3>, int> index_;
  std::vector<std::array<double, 3>> verts_;
  std::vector<std::array<int, 3>> tris_;
};

Polygon Rect(double hx, double hy) { return {{-hx, -hy}, {hx, -hy}, {hx, hy}, {-hx, hy}}; }

Polygon Circle(int n, double r, double cx = 0, double cy = 0) {
  return poly::RegularPolygon(n, r, 0, cx, cy);
}

Polygon Ellipse(int n, double a, double b) {
  Polygon p(n);
  for (int i = 0; i < n; ++i) {
    double s, c;
    poly::SinCos(2 * poly::kPi * i / n, &s, &c);
    p[i] = P2{a * c, b * s};
  }
  return p;
}

Polygon Star(int k, double r_out, double r_in) {
  Polygon p(2 * k);
  for (int i = 0; i < 2 * k; ++i) {
    double s, c;
    poly::SinCos(poly::kPi * i / k + poly::kPi / 2, &s, &c);
    const double r = (i % 2 == 0) ? r_out : r_in;
    p[i] = P2{r * c, r * s};
  }
  return p;
}

// Keeps the part of a convex polygon with y >= yc (Sutherland-Hodgman, one half-plane).
Polygon ClipBelow(const Polygon& p, double yc) {
  Polygon out;
  for (size_t i = 0; i < p.size(); ++i) {
    const P2 a = p[i], b = p[(i + 1) % p.size()];
    const bool ina = a.y >= yc, inb = b.y >= yc;
    if (ina) out.push_back(a);
    if (ina != inb) {
      const double t = (yc - a.y) / (b.y - a.y);
      out.push_back(P2{a.x + t * (b.x - a.x), yc});
    }
  }
  return out;
}

// A round section with a rectangular groove of width w and depth dep cut in from +x.
Polygon NotchedCircle(int n, double r, double w, double dep) {
  const Polygon c = Circle(n, r);
  const double h = w / 2;
  // Vertex i sits at angle (2i - 1) pi / n; on the +x side y grows counter-clockwise: find
  // the edges crossing y = -h and y = +h there, and replace the arc between them by the groove.
  Polygon out;
  P2 up{}, down{};
  int i_up = -1, i_down = -1;
  for (int i = 0; i < n; ++i) {
    const P2 a = c[i], b = c[(i + 1) % n];
    if (a.x > 0 && b.x > 0 && a.y < h && b.y >= h && i_up < 0) {
      const double t = (h - a.y) / (b.y - a.y);
      up = P2{a.x + t * (b.x - a.x), h};
      i_up = i;
    }
    if (a.x > 0 && b.x > 0 && a.y <= -h && b.y > -h) {
      const double t = (-h - a.y) / (b.y - a.y);
      down = P2{a.x + t * (b.x - a.x), -h};
      i_down = i;
    }
  }
  IWM_CHECK(i_up >= 0 && i_down >= 0, kFn, ": groove wider than the round section");
  out.push_back(up);
  for (int k = i_up + 1; k != i_down + 1; k = (k + 1) % n) out.push_back(c[k % n]);
  out.push_back(down);
  const double xin = std::min(up.x, down.x) - dep;
  out.push_back(P2{xin, -h});
  out.push_back(P2{xin, h});
  return out;
}

struct Sections {
  std::vector<Polygon> lower;  // plug sections entering the pocket (two for two_pin)
  Polygon upper;               // stepped: the wide part; two_pin: the bridge plate
};

Sections PlugSections(const ShapeParams& p) {
  const double s = p.size_m, a = p.aspect;
  Sections out;
  const std::string& f = p.family;
  if (f == "round")
    out.lower = {Circle(48, s / 2)};
  else if (f == "square")
    out.lower = {Rect(s / 2, s / 2)};
  else if (f == "rectangle")
    out.lower = {Rect(s / 2, s * a / 2)};
  else if (f == "triangle")
    out.lower = {poly::RegularPolygon(3, s / (2 * std::sqrt(3.0)), -poly::kPi / 2)};
  else if (f == "hexagon")
    out.lower = {poly::RegularPolygon(6, s / 2)};
  else if (f == "star")
    out.lower = {Star(p.points, s / 2, s / 2 * p.inner_ratio)};
  else if (f == "cross") {
    const double h = s / 2, t = s * a / 2;
    out.lower = {{{-t, -h},
                  {t, -h},
                  {t, -t},
                  {h, -t},
                  {h, t},
                  {t, t},
                  {t, h},
                  {-t, h},
                  {-t, t},
                  {-h, t},
                  {-h, -t},
                  {-t, -t}}};
  } else if (f == "l_shape") {
    const double h = s / 2, t = s * a;
    out.lower = {{{-h, -h}, {h, -h}, {h, -h + t}, {-h + t, -h + t}, {-h + t, h}, {-h, h}}};
  } else if (f == "t_shape") {
    const double h = s / 2, t = s * a;
    out.lower = {{{-t / 2, -h},
                  {t / 2, -h},
                  {t / 2, h - t},
                  {h, h - t},
                  {h, h},
                  {-h, h},
                  {-h, h - t},
                  {-t / 2, h - t}}};
  } else if (f == "keyed_round") {
    if (p.key == "flat")
      out.lower = {ClipBelow(Circle(48, s / 2), -s / 2 * (1 - 2 * p.inner_ratio))};
    else {
      // The groove becomes a ridge in the hole, narrowed by twice the clearance and chamfer:
      // keep at least 1.5 mm of it.
      const double w = std::max(s * 0.22, 2 * (p.clearance_m + p.chamfer_m) + 0.0015);
      IWM_CHECK(w < 0.6 * s, kFn, ": keyed_round groove too wide for the size (", w, " m for ", s,
                " m)");
      out.lower = {NotchedCircle(48, s / 2, w, s / 2 * p.inner_ratio)};
    }
  } else if (f == "oval")
    out.lower = {Ellipse(48, s / 2, s * a / 2)};
  else if (f == "two_pin") {
    // Pins far enough apart that the two holes (widened by clearance and chamfer) keep a
    // web of at least 2 mm between them.
    const double r = s * 0.18, cx = std::max(s / 2 - r, r + p.clearance_m + p.chamfer_m + 0.001);
    out.lower = {Circle(32, r, -cx, 0), Circle(32, r, cx, 0)};
    out.upper = Rect(cx + r + 2 * kMm, r + 2 * kMm);
  } else if (f == "stepped_round") {
    out.lower = {Circle(48, s / 2 * p.inner_ratio)};
    out.upper = Circle(48, s / 2);
  } else if (f == "stepped_square") {
    out.lower = {Rect(s / 2 * p.inner_ratio, s / 2 * p.inner_ratio)};
    out.upper = Rect(s / 2, s / 2);
  } else {
    Fail(kFn, ": unknown family '", f, "'");
  }
  return out;
}

double MaxRadius(const std::vector<Polygon>& ps) {
  double r = 0;
  for (const Polygon& p : ps)
    for (const P2& v : p) r = std::max(r, std::sqrt(v.x * v.x + v.y * v.y));
  return r;
}

void Bounds(const std::vector<Polygon>& ps, double* hx, double* hy) {
  *hx = *hy = 0;
  for (const Polygon& p : ps)
    for (const P2& v : p) {
      *hx = std::max(*hx, std::abs(v.x));
      *hy = std::max(*hy, std::abs(v.y));
    }
}

}  // namespace

const std::vector<std::string>& GeneratorFamilies() {
  static const std::vector<std::string> f = {
      "round", "square",  "rectangle",     "triangle",      "hexagon",
      "star",  "cross",   "l_shape",       "t_shape",       "keyed_round",
      "oval",  "two_pin", "stepped_round", "stepped_square"};
  return f;
}

int SymmetryOrder(const ShapeParams& p) {
  const std::string& f = p.family;
  if (f == "round") return 0;
  if (f == "square" || f == "cross" || f == "stepped_square") return 4;
  if (f == "rectangle" || f == "oval" || f == "two_pin") return 2;
  if (f == "triangle") return 3;
  if (f == "hexagon") return 6;
  if (f == "star") return p.points;
  if (f == "stepped_round") return 0;
  return 1;  // l_shape, t_shape, keyed_round
}

Json ShapeParams::ToJson() const {
  Json j = {{"family", family},
            {"size_m", size_m},
            {"aspect", aspect},
            {"plug_height_m", plug_height_m},
            {"pocket_depth_m", pocket_depth_m},
            {"floor_m", floor_m},
            {"wall_m", wall_m},
            {"clearance_m", clearance_m},
            {"chamfer_m", chamfer_m},
            {"outer", outer},
            {"points", points},
            {"inner_ratio", inner_ratio},
            {"key", key},
            {"grip_depth_m", grip_depth_m}};
  return j;
}

ShapeParams ShapeParams::FromJson(const Json& j, const std::string& where) {
  ShapeParams p;
  IWM_CHECK(j.is_object(), where, ": params must be an object");
  auto num = [&](const char* k, double* v) {
    if (!j.contains(k)) return;
    IWM_CHECK(j[k].is_number() && std::isfinite(j[k].get<double>()), where, ": params.", k,
              " must be a number");
    *v = j[k].get<double>();
  };
  auto str = [&](const char* k, std::string* v) {
    if (!j.contains(k)) return;
    IWM_CHECK(j[k].is_string(), where, ": params.", k, " must be a string");
    *v = j[k].get<std::string>();
  };
  IWM_CHECK(j.contains("family"), where, ": params.family missing");
  str("family", &p.family);
  num("size_m", &p.size_m);
  num("aspect", &p.aspect);
  num("plug_height_m", &p.plug_height_m);
  num("pocket_depth_m", &p.pocket_depth_m);
  num("floor_m", &p.floor_m);
  num("wall_m", &p.wall_m);
  num("clearance_m", &p.clearance_m);
  num("chamfer_m", &p.chamfer_m);
  str("outer", &p.outer);
  double pts = p.points;
  num("points", &pts);
  p.points = static_cast<int>(pts);
  num("inner_ratio", &p.inner_ratio);
  str("key", &p.key);
  num("grip_depth_m", &p.grip_depth_m);
  return p;
}

ShapeParams DrawParams(const GeneratorOptions& o, int index) {
  const std::vector<std::string>& fams = o.families.empty() ? GeneratorFamilies() : o.families;
  // A balanced list of families, shuffled by the seed: every index has the same marginal
  // distribution, so the last ids (the test split) are drawn like the others.
  std::vector<int> order(o.count);
  for (int i = 0; i < o.count; ++i) order[i] = i % static_cast<int>(fams.size());
  Rng shuffle = Rng(o.seed).Split(0xfa5e);
  for (int i = o.count - 1; i > 0; --i) std::swap(order[i], order[shuffle.Below(i + 1)]);
  Rng r = Rng(o.seed).Split(static_cast<uint64_t>(index) + 1);
  ShapeParams p;
  p.family = fams[order[index]];
  const std::string& f = p.family;
  p.size_m = Quant(r.Uniform(o.min_size_m, o.max_size_m));
  p.clearance_m = Quant(r.Uniform(o.min_clearance_m, o.max_clearance_m));
  p.pocket_depth_m = Quant(r.Uniform(0.010, 0.030));
  const double exposed = r.Uniform(0.010, 0.020);
  p.plug_height_m = Quant(std::clamp(p.pocket_depth_m + exposed, 0.015, 0.050));
  p.floor_m = Quant(r.Uniform(0.003, 0.008));
  p.wall_m = Quant(r.Uniform(0.004, 0.010));
  const double outer_draw = r.Uniform();
  p.outer = outer_draw < 0.5 ? "box" : (outer_draw < 0.8 ? "cylinder" : "hexagon");
  if (f == "two_pin") p.outer = "box";
  p.chamfer_m = (o.chamfer && r.Uniform() < 0.5) ? Quant(r.Uniform(0.0005, 0.0015)) : 0.0;
  p.chamfer_m = std::min(p.chamfer_m, Quant(p.wall_m / 3));
  if (f == "rectangle")
    p.aspect = Quant(r.Uniform(0.4, 0.7), 0.01);
  else if (f == "oval")
    p.aspect = Quant(r.Uniform(0.5, 0.75), 0.01);
  else if (f == "cross")
    p.aspect = Quant(r.Uniform(0.3, 0.45), 0.01);
  else if (f == "l_shape" || f == "t_shape")
    p.aspect = Quant(r.Uniform(0.35, 0.5), 0.01);
  else
    p.aspect = 1.0;
  if (f == "star") {
    p.points = 4 + static_cast<int>(r.Below(3));
    p.inner_ratio = Quant(r.Uniform(0.5, 0.65), 0.01);
  } else if (f == "keyed_round") {
    p.key = r.Uniform() < 0.5 ? "flat" : "tab";
    p.inner_ratio = Quant(r.Uniform(0.15, 0.3), 0.01);
    if (p.key == "tab")  // the ridge left in the hole must stay >= 1.5 mm wide (PlugSections)
      p.chamfer_m = std::max(
          0.0, std::min(p.chamfer_m, Quant((0.55 * p.size_m - 0.0015) / 2 - p.clearance_m)));
  } else if (f == "stepped_round" || f == "stepped_square") {
    p.inner_ratio = Quant(r.Uniform(0.55, 0.75), 0.01);
    p.size_m = std::max(p.size_m, 0.012);
  } else {
    p.inner_ratio = 0.5;
  }
  if (f == "star" || f == "cross" || f == "two_pin" || f == "l_shape" || f == "t_shape")
    p.size_m = std::max(p.size_m, 0.012);  // keep arms and pins at least a few mm wide
  const double exposed_m = p.plug_height_m - p.pocket_depth_m;
  p.grip_depth_m = Quant(std::min(0.4 * exposed_m, 0.012));
  return p;
}

Assembly BuildAssembly(const ShapeParams& p, const std::string& id) {
  CheckId(id, kFn);
  IWM_CHECK(p.size_m > 0.002 && p.size_m < 0.2, kFn, ": ", id, " size_m out of range (got ",
            p.size_m, ")");
  IWM_CHECK(p.clearance_m >= 0 && p.clearance_m < 0.005, kFn, ": ", id,
            " clearance_m out of range (got ", p.clearance_m, ")");
  IWM_CHECK(p.pocket_depth_m > 0.002 && p.plug_height_m > p.pocket_depth_m + 0.004, kFn, ": ", id,
            " plug_height_m must exceed pocket_depth_m by 4 mm (got ", p.plug_height_m, ", ",
            p.pocket_depth_m, ")");
  const Sections plug_sec = PlugSections(p);
  const double c = p.clearance_m;
  std::vector<Polygon> holes;
  for (const Polygon& s : plug_sec.lower) holes.push_back(poly::MitreOffset(s, c));
  const bool stepped = p.family == "stepped_round" || p.family == "stepped_square";
  const bool two_pin = p.family == "two_pin";
  Polygon counterbore;
  if (stepped) counterbore = poly::MitreOffset(plug_sec.upper, c);
  const std::vector<Polygon>& top_rings = stepped ? std::vector<Polygon>{counterbore} : holes;

  const double z_floor = p.floor_m, z_top = p.floor_m + p.pocket_depth_m;
  const double z_plug_top = z_floor + p.plug_height_m;
  const double ch = p.chamfer_m;

  // Socket outer outline around the widest ring.
  Polygon outer;
  {
    double hx, hy;
    Bounds(top_rings, &hx, &hy);
    const double rmax = MaxRadius(top_rings);
    if (p.outer == "box")
      outer = Rect(Quant(hx + p.wall_m), Quant(hy + p.wall_m));
    else if (p.outer == "cylinder")
      outer = Circle(64, Quant(rmax + p.wall_m));
    else if (p.outer == "hexagon")
      outer = poly::RegularPolygon(6, Quant(rmax + p.wall_m));
    else
      Fail(kFn, ": ", id, " unknown outer shape '", p.outer,
           "' (expected box, cylinder or hexagon)");
  }
  MeshBuilder sock;
  std::vector<Polygon> mouth;  // rings at the socket top (chamfer-widened)
  for (const Polygon& r : top_rings) mouth.push_back(ch > 0 ? poly::MitreOffset(r, ch) : r);
  sock.Cap(outer, mouth, z_top, true);
  sock.Wall(outer, 0.0, z_top, true);
  sock.Cap(outer, {}, 0.0, false);
  double z_wall_top = z_top - ch;
  for (size_t i = 0; i < top_rings.size(); ++i)
    if (ch > 0) sock.Band(top_rings[i], z_wall_top, mouth[i], z_top, false);
  if (stepped) {
    const double z_shoulder = z_floor + Quant(p.pocket_depth_m * 0.5);
    const double z_step = z_shoulder - 0.001;
    sock.Wall(counterbore, z_step, z_wall_top, false);
    sock.Cap(counterbore, {holes[0]}, z_step, true);
    sock.Wall(holes[0], z_floor, z_step, false);
    sock.Cap(holes[0], {}, z_floor, true);
  } else {
    for (const Polygon& h : holes) {
      sock.Wall(h, z_floor, z_wall_top, false);
      sock.Cap(h, {}, z_floor, true);
    }
  }

  MeshBuilder plug;
  if (stepped) {
    const double z_shoulder = z_floor + Quant(p.pocket_depth_m * 0.5);
    const Polygon& lo = plug_sec.lower[0];
    plug.Cap(lo, {}, z_floor, false);
    plug.Wall(lo, z_floor, z_shoulder, true);
    plug.Cap(plug_sec.upper, {lo}, z_shoulder, false);
    plug.Wall(plug_sec.upper, z_shoulder, z_plug_top, true);
    plug.Cap(plug_sec.upper, {}, z_plug_top, true);
  } else if (two_pin) {
    const double z_plate = z_top + 0.002;
    for (const Polygon& pin : plug_sec.lower) {
      plug.Cap(pin, {}, z_floor, false);
      plug.Wall(pin, z_floor, z_plate, true);
    }
    plug.Cap(plug_sec.upper, plug_sec.lower, z_plate, false);
    plug.Wall(plug_sec.upper, z_plate, z_plug_top, true);
    plug.Cap(plug_sec.upper, {}, z_plug_top, true);
  } else {
    const Polygon& s = plug_sec.lower[0];
    plug.Cap(s, {}, z_floor, false);
    plug.Wall(s, z_floor, z_plug_top, true);
    plug.Cap(s, {}, z_plug_top, true);
  }

  Assembly a;
  a.id = id;
  a.source = "generated";
  a.family = p.family;
  a.params = p.ToJson();
  a.params["symmetry"] = SymmetryOrder(p);
  TriMesh pm = plug.Finish("generated:" + id + "/plug");
  TriMesh sm = sock.Finish("generated:" + id + "/socket");
  a.plug_report = ValidateMesh(pm);
  a.socket_report = ValidateMesh(sm);
  IWM_CHECK(a.plug_report.clean() && a.socket_report.clean(), kFn, ": ", id, " (", p.family,
            ") produced a defective mesh: ", a.plug_report.Summary(), a.socket_report.Summary());
  a.plug = std::make_shared<const TriMesh>(std::move(pm));
  a.socket = std::make_shared<const TriMesh>(std::move(sm));
  // Hand above the plug, z down (180 degrees about x), fingertips grip_depth below the top.
  const double tip_z = z_plug_top - p.grip_depth_m;
  a.grasp = Pose(Eigen::Vector3d(0, 0, tip_z + kFingertipOffsetM), Eigen::Quaterniond(0, 1, 0, 0));
  a.disassembly_dist_m = z_top - z_floor;  // the plug's bottom reaches the socket top
  a.clearance_m = c;                       // by construction; Measure() recomputes it
  a.geometric_disassembly_m = a.disassembly_dist_m;
  return a;
}

std::vector<Assembly> Generate(const GeneratorOptions& o, const std::string& dir) {
  IWM_CHECK(o.count >= 1 && o.count <= 99999, kFn, ": count must be 1..99999 (got ", o.count, ")");
  IWM_CHECK(o.first_id >= 0 && o.first_id + o.count - 1 <= 99999, kFn,
            ": ids would exceed 99999 (first_id ", o.first_id, ", count ", o.count, ")");
  IWM_CHECK(
      o.min_clearance_m >= 0 && o.max_clearance_m >= o.min_clearance_m && o.max_clearance_m < 0.005,
      kFn, ": clearance range must satisfy 0 <= min <= max < 5 mm (got ", o.min_clearance_m, ", ",
      o.max_clearance_m, ")");
  IWM_CHECK(o.min_size_m >= 0.004 && o.max_size_m >= o.min_size_m && o.max_size_m <= 0.1, kFn,
            ": size range must satisfy 4 mm <= min <= max <= 100 mm (got ", o.min_size_m, ", ",
            o.max_size_m, ")");
  for (const std::string& f : o.families)
    IWM_CHECK(std::find(GeneratorFamilies().begin(), GeneratorFamilies().end(), f) !=
                  GeneratorFamilies().end(),
              kFn, ": unknown family '", f, "'");
  std::vector<Assembly> out(o.count);
  std::vector<std::string> ids(o.count);
  Progress progress(o.count, "generate");
  GlobalPool().ParallelFor(o.count, [&](size_t i, int) {
    char id[8];
    std::snprintf(id, sizeof id, "%05d", o.first_id + static_cast<int>(i));
    ids[i] = id;
    out[i] = BuildAssembly(DrawParams(o, static_cast<int>(i)), id);
    out[i].dir = dir;
    if (!dir.empty()) SaveAssembly(out[i], dir);
  });
  progress.Update(o.count);
  progress.Finish();
  if (!dir.empty()) {
    Json gen = {{"seed", o.seed},
                {"count", o.count},
                {"first_id", o.first_id},
                {"version", kGeneratorVersion},
                {"clearance_range_m", {o.min_clearance_m, o.max_clearance_m}},
                {"size_range_m", {o.min_size_m, o.max_size_m}},
                {"chamfer", o.chamfer},
                {"families", o.families.empty() ? Json(GeneratorFamilies()) : Json(o.families)}};
    WriteIndex(dir, ids, gen);
  }
  return out;
}

std::string DefaultSetDir(const std::string& cache_dir) {
  const std::string base = cache_dir.empty() ? DefaultCacheDir() : cache_dir;
  return base + "/generated-v" + std::to_string(kGeneratorVersion) + "-" +
         std::to_string(kDefaultSeed);
}

std::vector<Assembly> LoadDefaultSet(const std::string& cache_dir,
                                     const std::vector<std::string>& ids) {
  const std::string dir = DefaultSetDir(cache_dir);
  if (!FileExists(dir + "/index.json")) {
    // Generate into a private directory, then rename: a concurrent first use never sees half a set.
    const std::string tmp = dir + ".tmp." + std::to_string(::getpid());
    std::filesystem::remove_all(tmp);
    GeneratorOptions o;
    o.seed = kDefaultSeed;
    o.count = 100;
    Generate(o, tmp);
    std::error_code ec;
    std::filesystem::rename(tmp, dir, ec);
    if (ec) std::filesystem::remove_all(tmp);  // someone else won the race: use theirs
    IWM_CHECK(FileExists(dir + "/index.json"), kFn, ": could not create the default set in ", dir,
              " (", ec.message(), ")");
  }
  return LoadAssemblies(dir, ids, false);
}

}  // namespace iwm::assets
