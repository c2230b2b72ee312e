#include "assets/automate.h"

#include <console_bridge/console.h>
#include <urdf_parser/urdf_parser.h>

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "assets/mesh_io.h"
#include "assets/yaml_lite.h"
#include "core/atomic_file.h"
#include "core/error.h"
#include "core/log.h"
#include "core/progress.h"
#include "core/thread_pool.h"

namespace iwm::assets {
namespace fs = std::filesystem;
namespace {

constexpr const char* kFn = "assets.load_automate";

// The first of dir/name, dir/data/name, dir/yaml/name that exists ("" if none).
std::string FindFile(const std::string& dir, const std::string& name) {
  for (const char* sub : {"", "data/", "yaml/", "isaacgymenvs/tasks/automate/data/"}) {
    const std::string p = dir + "/" + sub + name;
    if (FileExists(p)) return p;
  }
  return "";
}

struct MeshRef {
  std::string path;
  Eigen::Vector3d scale = Eigen::Vector3d::Ones();
};

// Mesh file and scale named by a one-link URDF (collision geometry first, then visual).
MeshRef MeshFromUrdf(const std::string& urdf_path) {
  console_bridge::setLogLevel(console_bridge::CONSOLE_BRIDGE_LOG_NONE);
  urdf::ModelInterfaceSharedPtr model;
  try {
    model = urdf::parseURDFFile(urdf_path);
  } catch (const std::exception& e) {  // urdfdom throws on some malformed attributes
    Fail(kFn, ": cannot parse URDF ", urdf_path, " (", e.what(), ")");
  }
  IWM_CHECK(model != nullptr, kFn, ": cannot parse URDF ", urdf_path);
  for (const auto& [name, link] : model->links_) {
    std::vector<urdf::GeometrySharedPtr> geoms;
    for (const auto& c : link->collision_array) geoms.push_back(c->geometry);
    if (link->collision) geoms.push_back(link->collision->geometry);
    for (const auto& v : link->visual_array) geoms.push_back(v->geometry);
    for (const auto& g : geoms) {
      auto mesh = std::dynamic_pointer_cast<urdf::Mesh>(g);
      if (!mesh) continue;
      std::string file = mesh->filename;
      if (file.rfind("package://", 0) ==
          0) {  // package://<pkg>/rest -> rest, next to the URDF's parent
        const size_t slash = file.find('/', 10);
        file = slash == std::string::npos ? file.substr(10) : "../" + file.substr(slash + 1);
      } else if (file.rfind("file://", 0) == 0) {
        file = file.substr(7);
      }
      MeshRef r;
      r.path = fs::path(file).is_absolute()
                   ? file
                   : (fs::path(urdf_path).parent_path() / file).lexically_normal().string();
      r.scale = Eigen::Vector3d(mesh->scale.x, mesh->scale.y, mesh->scale.z);
      IWM_CHECK(r.scale.allFinite() && (r.scale.array() != 0).all() &&
                    (r.scale.array().abs() <= 1e6).all(),
                kFn, ": URDF ", urdf_path, ": mesh scale is (", r.scale.x(), ", ", r.scale.y(),
                ", ", r.scale.z(),
                ") (expected finite, non-zero factors of magnitude at most 1e6)");
      return r;
    }
  }
  Fail(kFn, ": URDF ", urdf_path, " has no mesh geometry");
}

std::shared_ptr<const TriMesh> LoadPart(const std::string& dir, const std::string& id,
                                        const char* part, ValidationReport* report) {
  MeshRef ref;
  ref.path = dir + "/mesh/" + id + "/asset_" + part + ".obj";
  const std::string urdf = dir + "/urdf/" + id + "_" + part + ".urdf";
  if (FileExists(urdf)) ref = MeshFromUrdf(urdf);
  IWM_CHECK(FileExists(ref.path), kFn, ": assembly ", id, ": ", part,
            " mesh not found: ", ref.path);
  TriMesh m = LoadMesh(ref.path);
  for (int k = 0; k < 3; ++k) m.vertices.col(k) *= ref.scale[k];
  if (ref.scale.prod() < 0)
    m.faces.col(1).swap(m.faces.col(2));  // a mirroring scale flips orientation
  *report = ValidateMesh(m);
  IWM_CHECK(report->ok(), kFn, ": assembly ", id, ": ", part,
            " mesh cannot be used: ", report->errors.front().message);
  return std::make_shared<const TriMesh>(std::move(m));
}

}  // namespace

std::vector<std::string> ListAutomateIds(const std::string& dir) {
  IWM_CHECK(fs::is_directory(dir), kFn, ": not a directory: ", dir);
  IWM_CHECK(fs::is_directory(dir + "/mesh"), kFn, ": ", dir,
            " is not an AutoMate directory (expected a mesh/ folder with <id>/asset_plug.obj)");
  std::vector<std::string> ids;
  for (const auto& e : fs::directory_iterator(dir + "/mesh")) {
    if (!e.is_directory()) continue;
    const std::string id = e.path().filename().string();
    if (FileExists(e.path().string() + "/asset_plug.obj") &&
        FileExists(e.path().string() + "/asset_socket.obj"))
      ids.push_back(id);
  }
  std::sort(ids.begin(), ids.end());
  IWM_CHECK(!ids.empty(), kFn, ": no assemblies under ", dir,
            "/mesh (expected <id>/asset_plug.obj and asset_socket.obj)");
  return ids;
}

std::vector<Assembly> LoadAutomate(const std::string& dir, const AutomateOptions& options) {
  const std::vector<std::string> all = ListAutomateIds(dir);
  std::vector<std::string> ids = options.ids.empty() ? all : options.ids;
  for (const std::string& id : ids) {
    IWM_CHECK(std::binary_search(all.begin(), all.end(), id), kFn, ": assembly id '", id,
              "' not found in ", dir, "/mesh (", all.size(), " ids there, from ", all.front(),
              " to ", all.back(), ")");
  }
  const std::string grasp_file = FindFile(dir, "plug_grasps.json");
  const std::string dist_file = FindFile(dir, "disassembly_dist.json");
  const std::string info_file = FindFile(dir, "automate_asset_info.yaml");
  IWM_CHECK(!grasp_file.empty(), kFn, ": ", dir, " has no plug_grasps.json");
  IWM_CHECK(!dist_file.empty(), kFn, ": ", dir, " has no disassembly_dist.json");
  const Json grasps = ReadJsonFile(grasp_file);
  const Json dists = ReadJsonFile(dist_file);
  const Json info = info_file.empty() ? Json::object() : ReadYamlLiteFile(info_file);

  std::vector<Assembly> out(ids.size());
  for (size_t i = 0; i < ids.size(); ++i) {  // metadata first: cheap, and errors come early
    Assembly& a = out[i];
    a.id = ids[i];
    a.source = "automate";
    a.dir = dir;
    const std::string key = "asset_" + a.id;
    IWM_CHECK(grasps.contains(key), kFn, ": ", grasp_file, " has no entry ", key);
    const Json& g = grasps[key];
    IWM_CHECK(g.is_array() && g.size() == 7, kFn, ": ", grasp_file, " entry ", key,
              " must be 7 numbers (x, y, z, qw, qx, qy, qz) (got ", g.dump(), ")");
    double v[7];
    for (int k = 0; k < 7; ++k) {
      IWM_CHECK(g[k].is_number() && std::isfinite(g[k].get<double>()), kFn, ": ", grasp_file,
                " entry ", key, " value ", k, " is not a finite number");
      v[k] = g[k].get<double>();
    }
    const Eigen::Quaterniond q(v[3], v[4], v[5], v[6]);  // stored w first
    IWM_CHECK(std::abs(q.norm() - 1) < 1e-3, kFn, ": ", grasp_file, " entry ", key,
              " quaternion is not unit (norm ", q.norm(), ")");
    a.grasp = Pose(Eigen::Vector3d(v[0], v[1], v[2]), q);
    IWM_CHECK(dists.contains(key) && dists[key].is_number(), kFn, ": ", dist_file,
              " has no number for ", key);
    a.disassembly_dist_m = dists[key].get<double>();
    IWM_CHECK(std::isfinite(a.disassembly_dist_m) && a.disassembly_dist_m > 0, kFn, ": ", dist_file,
              " ", key, " must be > 0 (got ", a.disassembly_dist_m, ")");
    if (info.contains(key)) {
      const Json& e = info[key];
      auto read = [&](const std::string& part, double* density, double* friction) {
        const std::string k = a.id + "_" + part;
        if (!e.contains(k)) return;
        const Json& p = e[k];
        IWM_CHECK(p.is_object(), kFn, ": ", info_file, " ", k, " must be a mapping (got ", p.dump(),
                  ")");
        for (auto [name, value] :
             {std::pair{"density", density}, std::pair{"friction", friction}}) {
          if (!p.contains(name)) continue;
          const Json& x = p[name];
          IWM_CHECK(x.is_number() && std::isfinite(x.get<double>()), kFn, ": ", info_file, " ", k,
                    ".", name, " is ", x.is_number() ? std::to_string(x.get<double>()) : x.dump(),
                    " (expected a finite number)");
          *value = x.get<double>();
        }
        IWM_CHECK(*density > 0 && *friction >= 0, kFn, ": ", info_file, " ", k, " has density ",
                  *density, " and friction ", *friction, " (expected > 0 and >= 0)");
      };
      read("plug", &a.plug_density, &a.plug_friction);
      read("socket", &a.socket_density, &a.socket_friction);
    }
  }
  Progress progress(static_cast<int64_t>(ids.size()), "load automate");
  std::vector<std::string> errors(ids.size());
  // Meshes in parallel (each assembly independent; measurement runs serially inside).
  GlobalPool().ParallelFor(ids.size(), [&](size_t i, int) {
    try {
      Assembly& a = out[i];
      a.plug = LoadPart(dir, a.id, "plug", &a.plug_report);
      a.socket = LoadPart(dir, a.id, "socket", &a.socket_report);
      if (options.measure) Measure(a);
    } catch (const std::exception& e) {
      errors[i] = e.what();
    }
  });
  for (const std::string& e : errors) IWM_CHECK(e.empty(), e);
  if (options.progress) {
    progress.Update(static_cast<int64_t>(ids.size()));
    progress.Finish();
  }
  return out;
}

}  // namespace iwm::assets
