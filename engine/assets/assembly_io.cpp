#include "assets/assembly_io.h"

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "assets/mesh_io.h"
#include "core/atomic_file.h"
#include "core/error.h"
#include "core/thread_pool.h"

namespace iwm::assets {
namespace {
constexpr const char* kFn = "assets.load";

double Num(const Json& j, const char* key, const std::string& where, double fallback,
           bool required) {
  if (!j.contains(key) || j[key].is_null()) {
    IWM_CHECK(!required, kFn, ": ", where, " has no '", key, "'");
    return fallback;
  }
  IWM_CHECK(j[key].is_number(), kFn, ": ", where, " field '", key, "' must be a number (got ",
            j[key].dump(), ")");
  const double v = j[key].get<double>();
  IWM_CHECK(std::isfinite(v), kFn, ": ", where, " field '", key, "' is not finite");
  return v;
}
}  // namespace

void SaveAssembly(const Assembly& a, const std::string& dir) {
  CheckId(a.id, "assets.save");
  IWM_CHECK(a.plug && a.socket, "assets.save: assembly ", a.id, " has no meshes");
  const std::string d = dir + "/" + a.id;
  MakeDirs(d);
  SaveMesh(*a.plug, d + "/plug.obj");
  SaveMesh(*a.socket, d + "/socket.obj");
  Json j;
  j["format"] = kAssemblyFormat;
  j["id"] = a.id;
  j["source"] = a.source;
  j["family"] = a.family;
  j["params"] = a.params;
  j["grasp"] = {
      {"frame", "hand (palm) in plug frame, hand z down; fingertip centre 0.1034 m along hand z"},
      {"position", {a.grasp.p.x(), a.grasp.p.y(), a.grasp.p.z()}},
      {"quat_wxyz", {a.grasp.q.w(), a.grasp.q.x(), a.grasp.q.y(), a.grasp.q.z()}}};
  j["disassembly_dist_m"] = a.disassembly_dist_m;
  j["clearance_m"] = std::isfinite(a.clearance_m) ? Json(a.clearance_m) : Json(nullptr);
  j["plug_density"] = a.plug_density;
  j["socket_density"] = a.socket_density;
  j["plug_friction"] = a.plug_friction;
  j["socket_friction"] = a.socket_friction;
  WriteJsonFile(d + "/assembly.json", j);
}

void WriteIndex(const std::string& dir, const std::vector<std::string>& ids,
                const Json& generator) {
  Json j;
  j["format"] = kAssemblyFormat;
  j["ids"] = ids;
  j["generator"] = generator;
  j["test_ids"] = SplitIds(ids).test;
  WriteJsonFile(dir + "/index.json", j);
}

std::vector<std::string> ListAssemblyIds(const std::string& dir) {
  const std::string index = dir + "/index.json";
  IWM_CHECK(FileExists(index), kFn, ": ", dir, " is not an assembly directory (no index.json)");
  const Json j = ReadJsonFile(index);
  IWM_CHECK(j.contains("format") && j["format"] == kAssemblyFormat, kFn, ": ", index,
            " has format ", j.contains("format") ? j["format"].dump() : "none", " (expected \"",
            kAssemblyFormat, "\")");
  IWM_CHECK(j.contains("ids") && j["ids"].is_array(), kFn, ": ", index, " has no 'ids' list");
  std::vector<std::string> ids;
  for (const Json& e : j["ids"]) {
    IWM_CHECK(e.is_string(), kFn, ": ", index, " ids must be strings");
    CheckId(e.get<std::string>(), kFn);
    ids.push_back(e.get<std::string>());
  }
  return ids;
}

std::vector<Assembly> LoadAssemblies(const std::string& dir, const std::vector<std::string>& want,
                                     bool measure) {
  const std::vector<std::string> all = ListAssemblyIds(dir);
  std::vector<std::string> ids = want.empty() ? all : want;
  for (const std::string& id : ids)
    IWM_CHECK(std::find(all.begin(), all.end(), id) != all.end(), kFn, ": assembly id '", id,
              "' not in ", dir, "/index.json");
  std::vector<Assembly> out(ids.size());
  std::vector<std::string> errors(ids.size());
  GlobalPool().ParallelFor(ids.size(), [&](size_t i, int) {
    try {
      Assembly& a = out[i];
      const std::string d = dir + "/" + ids[i];
      const std::string jf = d + "/assembly.json";
      const Json j = ReadJsonFile(jf);
      IWM_CHECK(j.value("id", "") == ids[i], kFn, ": ", jf, " has id ", j.value("id", "<none>"),
                " (expected ", ids[i], ")");
      a.id = ids[i];
      a.dir = dir;
      a.source = j.value("source", "generated");
      a.family = j.value("family", "");
      a.params = j.value("params", Json::object());
      IWM_CHECK(j.contains("grasp") && j["grasp"].is_object(), kFn, ": ", jf, " has no grasp");
      const Json& g = j["grasp"];
      IWM_CHECK(g.contains("position") && g["position"].is_array() && g["position"].size() == 3 &&
                    g.contains("quat_wxyz") && g["quat_wxyz"].is_array() &&
                    g["quat_wxyz"].size() == 4,
                kFn, ": ", jf, " grasp needs position[3] and quat_wxyz[4]");
      double v[7];
      for (int k = 0; k < 3; ++k) v[k] = g["position"][k].get<double>();
      for (int k = 0; k < 4; ++k) v[3 + k] = g["quat_wxyz"][k].get<double>();
      const Eigen::Quaterniond q(v[3], v[4], v[5], v[6]);
      IWM_CHECK(std::abs(q.norm() - 1) < 1e-3, kFn, ": ", jf,
                " grasp quaternion is not unit (norm ", q.norm(), ")");
      a.grasp = Pose(Eigen::Vector3d(v[0], v[1], v[2]), q);
      a.disassembly_dist_m = Num(j, "disassembly_dist_m", jf, 0, true);
      a.clearance_m = Num(j, "clearance_m", jf, std::nan(""), false);
      a.plug_density = Num(j, "plug_density", jf, 8000, false);
      a.socket_density = Num(j, "socket_density", jf, 8000, false);
      a.plug_friction = Num(j, "plug_friction", jf, 0.5, false);
      a.socket_friction = Num(j, "socket_friction", jf, 0.5, false);
      IWM_CHECK(a.plug_density > 0 && a.socket_density > 0 && a.plug_friction >= 0 &&
                    a.socket_friction >= 0,
                kFn, ": ", jf, " densities must be > 0 and frictions >= 0");
      for (const char* part : {"plug", "socket"}) {
        TriMesh m = LoadMesh(d + "/" + part + ".obj");
        ValidationReport r = ValidateMesh(m);
        IWM_CHECK(r.ok(), kFn, ": ", r.errors.front().message);
        auto mp = std::make_shared<const TriMesh>(std::move(m));
        if (std::string(part) == "plug") {
          a.plug = mp;
          a.plug_report = r;
        } else {
          a.socket = mp;
          a.socket_report = r;
        }
      }
      a.geometric_disassembly_m = MeasureDisassemblyDistance(*a.plug, *a.socket);
      if (measure || !std::isfinite(a.clearance_m)) Measure(a);
    } catch (const std::exception& e) {
      errors[i] = e.what();
    }
  });
  for (const std::string& e : errors) IWM_CHECK(e.empty(), e);
  return out;
}

}  // namespace iwm::assets
