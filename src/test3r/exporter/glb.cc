// scene.glb: the masked points as a POINTS primitive with vertex colours and one LINES frustum per
// camera, in upstream's demo frame: the scene is moved by inv(c2w_0 @ OPENGL @ roty(180)), i.e.
// into camera 0's frame with x and y negated, so that glTF's y axis points up. mesh.glb: the TSDF
// mesh (mesh.cc) as TRIANGLES in the same frame, so the two files overlay.

#include <tiny_gltf.h>
#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <sstream>

#include "test3r/exporter/internal.h"
#include "test3r/util/error.h"

namespace test3r::exporter::internal {

namespace {

// upstream dust3r/viz.py CAM_COLORS
const uint8_t kCamColors[][3] = {{255, 0, 0},     {0, 0, 255},   {0, 255, 0},     {255, 0, 255},
                                 {255, 204, 0},   {0, 204, 204}, {128, 255, 255}, {255, 128, 255},
                                 {255, 255, 128}, {0, 0, 0},     {128, 128, 128}};

struct Affine {
  double m[3][4];
  void Apply(const double p[3], float out[3]) const {
    for (int r = 0; r < 3; ++r)
      out[r] = static_cast<float>(m[r][0] * p[0] + m[r][1] * p[1] + m[r][2] * p[2] + m[r][3]);
  }
};

// diag(-1, -1, 1) @ inverse(c2w_0)
Affine SceneTransform(const at::Tensor& c2w0) {
  const at::Tensor w2c = c2w0.inverse();
  Affine a;
  const double flip[3] = {-1, -1, 1};
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) a.m[r][c] = flip[r] * w2c[r][c].item<double>();
  return a;
}

double AutoCamSize(const std::vector<View>& views, const Points& points) {
  // 15% of the median distance between a camera and its nearest neighbour...
  std::vector<double> nearest;
  for (size_t a = 0; a < views.size(); ++a) {
    double best = std::numeric_limits<double>::infinity();
    for (size_t b = 0; b < views.size(); ++b) {
      if (a == b) continue;
      double d2 = 0;
      for (int r = 0; r < 3; ++r) {
        const double d =
            views[a].cam_to_world[r][3].item<double>() - views[b].cam_to_world[r][3].item<double>();
        d2 += d * d;
      }
      best = std::min(best, std::sqrt(d2));
    }
    if (std::isfinite(best) && best > 0) nearest.push_back(best);
  }
  if (!nearest.empty()) {
    std::nth_element(nearest.begin(), nearest.begin() + nearest.size() / 2, nearest.end());
    return 0.15 * nearest[nearest.size() / 2];
  }
  // ...or (cameras all at one place) 5% of the points' bounding-box diagonal.
  const double diagonal = BoundingBoxDiagonal(points.xyz);
  return diagonal > 0 ? 0.05 * diagonal : 0.05;
}

// Appends raw bytes to the buffer at a 4-byte boundary and returns the new buffer view index.
int AddView(tinygltf::Model& model, const void* data, size_t bytes, int target) {
  auto& buf = model.buffers[0].data;
  while (buf.size() % 4) buf.push_back(0);
  tinygltf::BufferView view;
  view.buffer = 0;
  view.byteOffset = buf.size();
  view.byteLength = bytes;
  view.target = target;
  const auto* p = static_cast<const unsigned char*>(data);
  buf.insert(buf.end(), p, p + bytes);
  model.bufferViews.push_back(view);
  return static_cast<int>(model.bufferViews.size()) - 1;
}

int AddAccessor(tinygltf::Model& model, int view, int component, int type, size_t count,
                bool normalized, const std::vector<double>& min = {},
                const std::vector<double>& max = {}) {
  tinygltf::Accessor a;
  a.bufferView = view;
  a.byteOffset = 0;
  a.componentType = component;
  a.type = type;
  a.count = count;
  a.normalized = normalized;
  a.minValues = min;
  a.maxValues = max;
  model.accessors.push_back(a);
  return static_cast<int>(model.accessors.size()) - 1;
}

// POSITION (with the min/max glTF requires) and COLOR_0 attributes of one primitive.
void AddVertices(tinygltf::Model& model, const std::vector<float>& xyz,
                 const std::vector<uint8_t>& rgba, tinygltf::Primitive* prim) {
  const size_t count = xyz.size() / 3;
  std::vector<double> lo(3, std::numeric_limits<double>::infinity()), hi(3, -lo[0]);
  for (size_t k = 0; k < count; ++k)
    for (int r = 0; r < 3; ++r) {
      lo[r] = std::min(lo[r], static_cast<double>(xyz[3 * k + r]));
      hi[r] = std::max(hi[r], static_cast<double>(xyz[3 * k + r]));
    }
  const int pv =
      AddView(model, xyz.data(), xyz.size() * sizeof(float), TINYGLTF_TARGET_ARRAY_BUFFER);
  prim->attributes["POSITION"] = AddAccessor(model, pv, TINYGLTF_COMPONENT_TYPE_FLOAT,
                                             TINYGLTF_TYPE_VEC3, count, false, lo, hi);
  const int cv = AddView(model, rgba.data(), rgba.size(), TINYGLTF_TARGET_ARRAY_BUFFER);
  prim->attributes["COLOR_0"] = AddAccessor(model, cv, TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE,
                                            TINYGLTF_TYPE_VEC4, count, true);
}

void AddMeshNode(tinygltf::Model& model, tinygltf::Primitive prim, const std::string& name) {
  tinygltf::Mesh mesh;
  mesh.name = name;
  mesh.primitives.push_back(std::move(prim));
  model.meshes.push_back(mesh);
  tinygltf::Node node;
  node.name = name;
  node.mesh = static_cast<int>(model.meshes.size()) - 1;
  model.nodes.push_back(node);
  model.scenes[0].nodes.push_back(static_cast<int>(model.nodes.size()) - 1);
}

// Vertices (3 floats, 3 colour bytes each) moved into the glTF frame, with opaque RGBA colours.
void SceneVertices(const Affine& t, const std::vector<float>& xyz, const std::vector<uint8_t>& rgb,
                   std::vector<float>* out_xyz, std::vector<uint8_t>* out_rgba) {
  const size_t n = xyz.size() / 3;
  out_xyz->resize(3 * n);
  out_rgba->resize(4 * n);
  for (size_t k = 0; k < n; ++k) {
    const double p[3] = {xyz[3 * k], xyz[3 * k + 1], xyz[3 * k + 2]};
    t.Apply(p, &(*out_xyz)[3 * k]);
    std::memcpy(&(*out_rgba)[4 * k], &rgb[3 * k], 3);
    (*out_rgba)[4 * k + 3] = 255;
  }
}

tinygltf::Model EmptyModel() {
  tinygltf::Model model;
  model.asset.version = "2.0";
  model.asset.generator = "test3r";
  model.buffers.resize(1);
  model.scenes.resize(1);
  model.defaultScene = 0;
  return model;
}

std::string Serialise(tinygltf::Model& model, const char* name) {
  std::ostringstream stream;
  tinygltf::TinyGLTF writer;
  if (!writer.WriteGltfSceneToStream(&model, stream, false, true)) Fail("cannot serialise ", name);
  return stream.str();
}

}  // namespace

std::string MeshGlbBytes(const std::vector<View>& views, const Mesh& mesh) {
  tinygltf::Model model = EmptyModel();
  const Affine t = SceneTransform(views[0].cam_to_world);
  std::vector<float> xyz;
  std::vector<uint8_t> rgba;
  SceneVertices(t, mesh.xyz, mesh.rgb, &xyz, &rgba);
  // The transform is a rotation (x and y negated), so the triangles keep their winding.
  tinygltf::Primitive prim;
  prim.mode = TINYGLTF_MODE_TRIANGLES;
  AddVertices(model, xyz, rgba, &prim);
  const int iv = AddView(model, mesh.triangles.data(), mesh.triangles.size() * sizeof(uint32_t),
                         TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER);
  prim.indices = AddAccessor(model, iv, TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT, TINYGLTF_TYPE_SCALAR,
                             mesh.triangles.size(), false);
  AddMeshNode(model, std::move(prim), "mesh");
  return Serialise(model, "mesh.glb");
}

std::string GlbBytes(const std::vector<View>& views, const Points& points, double cam_size) {
  tinygltf::Model model = EmptyModel();
  const Affine t = SceneTransform(views[0].cam_to_world);

  if (points.size() > 0) {
    std::vector<float> xyz;
    std::vector<uint8_t> rgba;
    SceneVertices(t, points.xyz, points.rgb, &xyz, &rgba);
    tinygltf::Primitive prim;
    prim.mode = TINYGLTF_MODE_POINTS;
    AddVertices(model, xyz, rgba, &prim);
    AddMeshNode(model, std::move(prim), "points");
  }

  // Frusta: apex at the camera centre, the image corners at depth `size`; 8 segments each.
  const double size = cam_size > 0 ? cam_size : AutoCamSize(views, points);
  std::vector<float> xyz;
  std::vector<uint8_t> rgba;
  std::vector<uint32_t> indices;
  for (const View& v : views) {
    const double corners[4][2] = {
        {0, 0}, {1.0 * v.width, 0}, {1.0 * v.width, 1.0 * v.height}, {0, 1.0 * v.height}};
    const uint32_t base = static_cast<uint32_t>(xyz.size() / 3);
    std::vector<std::array<double, 3>> cam = {{0, 0, 0}};
    for (const auto& c : corners)
      cam.push_back({(c[0] - v.k.cx) / v.k.fx * size, (c[1] - v.k.cy) / v.k.fy * size, size});
    for (const auto& pc : cam) {
      double world[3];
      for (int r = 0; r < 3; ++r) {
        world[r] = v.cam_to_world[r][3].item<double>();
        for (int c = 0; c < 3; ++c) world[r] += v.cam_to_world[r][c].item<double>() * pc[c];
      }
      float out[3];
      t.Apply(world, out);
      xyz.insert(xyz.end(), out, out + 3);
      const uint8_t* colour = kCamColors[v.index % 11];
      rgba.insert(rgba.end(), {colour[0], colour[1], colour[2], 255});
    }
    for (uint32_t k = 1; k <= 4; ++k) {
      indices.insert(indices.end(), {base, base + k});                // apex to corner
      indices.insert(indices.end(), {base + k, base + (k % 4) + 1});  // image border
    }
  }
  tinygltf::Primitive lines;
  lines.mode = TINYGLTF_MODE_LINE;
  AddVertices(model, xyz, rgba, &lines);
  const int iv = AddView(model, indices.data(), indices.size() * sizeof(uint32_t),
                         TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER);
  lines.indices = AddAccessor(model, iv, TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT, TINYGLTF_TYPE_SCALAR,
                              indices.size(), false);
  AddMeshNode(model, std::move(lines), "cameras");

  return Serialise(model, "scene.glb");
}

}  // namespace test3r::exporter::internal
