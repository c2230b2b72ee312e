#include "assets/mesh_props.h"

#include <cmath>
#include <numeric>
#include <vector>

#include "core/error.h"

namespace iwm::assets {

using Eigen::Vector3d;

Aabb BoundingBox(const TriMesh& mesh) {
  Aabb box;
  if (mesh.num_vertices() == 0) return box;
  box.lo = mesh.vertices.colwise().minCoeff().transpose();
  box.hi = mesh.vertices.colwise().maxCoeff().transpose();
  return box;
}

double SurfaceArea(const TriMesh& mesh) {
  double a = 0;
  for (int f = 0; f < mesh.num_faces(); ++f) {
    const Vector3d p0 = mesh.vertices.row(mesh.faces(f, 0)).transpose();
    const Vector3d p1 = mesh.vertices.row(mesh.faces(f, 1)).transpose();
    const Vector3d p2 = mesh.vertices.row(mesh.faces(f, 2)).transpose();
    a += 0.5 * (p1 - p0).cross(p2 - p0).norm();
  }
  return a;
}

double SignedVolume(const TriMesh& mesh) {
  double v = 0;
  for (int f = 0; f < mesh.num_faces(); ++f) {
    const Vector3d p0 = mesh.vertices.row(mesh.faces(f, 0)).transpose();
    const Vector3d p1 = mesh.vertices.row(mesh.faces(f, 1)).transpose();
    const Vector3d p2 = mesh.vertices.row(mesh.faces(f, 2)).transpose();
    v += p0.dot(p1.cross(p2));
  }
  return v / 6.0;
}

MassProperties ComputeMassProperties(const TriMesh& mesh, double density) {
  IWM_CHECK(std::isfinite(density) && density > 0,
            "assets.mass_properties: density must be > 0 (got ", density, ") for ", mesh.name);
  // Integrals of 1, x, y, z, x^2, y^2, z^2, xy, yz, zx over the solid, relative to a
  // reference point near the mesh (reduces cancellation far from the origin).
  const Vector3d ref =
      mesh.num_vertices() ? Vector3d(mesh.vertices.colwise().mean().transpose()) : Vector3d::Zero();
  double intg[10] = {0};
  for (int f = 0; f < mesh.num_faces(); ++f) {
    const Vector3d a = mesh.vertices.row(mesh.faces(f, 0)).transpose() - ref;
    const Vector3d b = mesh.vertices.row(mesh.faces(f, 1)).transpose() - ref;
    const Vector3d c = mesh.vertices.row(mesh.faces(f, 2)).transpose() - ref;
    const Vector3d d = (b - a).cross(c - a);
    Vector3d f1, f2, f3, g0, g1, g2;
    for (int k = 0; k < 3; ++k) {
      const double w0 = a[k], w1 = b[k], w2 = c[k];
      const double t0 = w0 + w1, t1 = w0 * w0, t2 = t1 + w1 * t0;
      f1[k] = t0 + w2;
      f2[k] = t2 + w2 * f1[k];
      f3[k] = w0 * t1 + w1 * t2 + w2 * f2[k];
      g0[k] = f2[k] + w0 * (f1[k] + w0);
      g1[k] = f2[k] + w1 * (f1[k] + w1);
      g2[k] = f2[k] + w2 * (f1[k] + w2);
    }
    intg[0] += d[0] * f1[0];
    intg[1] += d[0] * f2[0];
    intg[2] += d[1] * f2[1];
    intg[3] += d[2] * f2[2];
    intg[4] += d[0] * f3[0];
    intg[5] += d[1] * f3[1];
    intg[6] += d[2] * f3[2];
    intg[7] += d[0] * (a[1] * g0[0] + b[1] * g1[0] + c[1] * g2[0]);
    intg[8] += d[1] * (a[2] * g0[1] + b[2] * g1[1] + c[2] * g2[1]);
    intg[9] += d[2] * (a[0] * g0[2] + b[0] * g1[2] + c[0] * g2[2]);
  }
  const double mult[10] = {1.0 / 6,  1.0 / 24, 1.0 / 24,  1.0 / 24,  1.0 / 60,
                           1.0 / 60, 1.0 / 60, 1.0 / 120, 1.0 / 120, 1.0 / 120};
  for (int i = 0; i < 10; ++i) intg[i] *= mult[i];
  MassProperties mp;
  mp.volume = intg[0];
  IWM_CHECK(mp.volume > 0, "assets.mass_properties: mesh '", mesh.name,
            "' encloses no positive volume (got ", mp.volume, " m^3; open or inward mesh?)");
  mp.mass = density * mp.volume;
  const Vector3d c(intg[1] / mp.volume, intg[2] / mp.volume, intg[3] / mp.volume);
  mp.com = c + ref;
  Eigen::Matrix3d I;
  I(0, 0) = intg[5] + intg[6] - mp.volume * (c[1] * c[1] + c[2] * c[2]);
  I(1, 1) = intg[4] + intg[6] - mp.volume * (c[2] * c[2] + c[0] * c[0]);
  I(2, 2) = intg[4] + intg[5] - mp.volume * (c[0] * c[0] + c[1] * c[1]);
  I(0, 1) = I(1, 0) = -(intg[7] - mp.volume * c[0] * c[1]);
  I(1, 2) = I(2, 1) = -(intg[8] - mp.volume * c[1] * c[2]);
  I(0, 2) = I(2, 0) = -(intg[9] - mp.volume * c[2] * c[0]);
  mp.inertia_com = density * I;
  return mp;
}

int FaceComponents(const TriMesh& mesh, std::vector<int>* component) {
  const int nv = mesh.num_vertices(), nf = mesh.num_faces();
  std::vector<int> parent(nv);
  std::iota(parent.begin(), parent.end(), 0);
  auto find = [&](int x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  };
  for (int f = 0; f < nf; ++f) {
    const int a = find(mesh.faces(f, 0));
    for (int c = 1; c < 3; ++c) {
      const int b = find(mesh.faces(f, c));
      if (a != b) parent[b] = a;
    }
  }
  std::vector<int> label(nv, -1);
  int count = 0;
  component->assign(nf, 0);
  for (int f = 0; f < nf; ++f) {
    const int r = find(mesh.faces(f, 0));
    if (label[r] < 0) label[r] = count++;
    (*component)[f] = label[r];
  }
  return count;
}

}  // namespace iwm::assets
