#include "test3r/viewer/viewer.h"

#include <spawn.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <numeric>

#include "test3r/util/error.h"
#include "test3r/util/fs.h"
#include "test3r/viewer/internal.h"

#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ != __ORDER_LITTLE_ENDIAN__
#error "the page reads the arrays as little-endian; add byte swapping for this target"
#endif

extern char** environ;

namespace test3r::viewer {

using nlohmann::json;

namespace detail {

std::string_view AssetBytes(std::string_view name) {
  for (const Asset& a : Assets())
    if (name == a.name) return a.bytes;
  Fail("viewer: no embedded file ", name);
}

std::string EncodeBase64(std::string_view bytes) {
  static constexpr char kAlphabet[] =
      "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((bytes.size() + 2) / 3 * 4);
  const auto* p = reinterpret_cast<const unsigned char*>(bytes.data());
  size_t i = 0;
  for (; i + 3 <= bytes.size(); i += 3) {
    const uint32_t v = (uint32_t{p[i]} << 16) | (uint32_t{p[i + 1]} << 8) | p[i + 2];
    out += kAlphabet[v >> 18];
    out += kAlphabet[(v >> 12) & 63];
    out += kAlphabet[(v >> 6) & 63];
    out += kAlphabet[v & 63];
  }
  const size_t rest = bytes.size() - i;
  if (rest) {
    uint32_t v = uint32_t{p[i]} << 16;
    if (rest == 2) v |= uint32_t{p[i + 1]} << 8;
    out += kAlphabet[v >> 18];
    out += kAlphabet[(v >> 12) & 63];
    out += rest == 2 ? kAlphabet[(v >> 6) & 63] : '=';
    out += '=';
  }
  return out;
}

std::vector<size_t> SubsampleIndices(size_t n, size_t max_count) {
  std::vector<size_t> indices;
  if (n <= max_count) {
    indices.resize(n);
    std::iota(indices.begin(), indices.end(), size_t{0});
    return indices;
  }
  indices.reserve(max_count);
  for (size_t k = 0; k < max_count; ++k)
    indices.push_back(static_cast<size_t>(static_cast<unsigned __int128>(k) * n / max_count));
  return indices;
}

std::string EscapeForScript(std::string text) {
  std::string out;
  out.reserve(text.size());
  for (char c : text) {
    if (c == '<')
      out += "\\u003c";
    else
      out += c;
  }
  return out;
}

}  // namespace detail

namespace {

template <typename T>
std::string Base64Of(const std::vector<T>& values) {
  return detail::EncodeBase64(
      std::string_view(reinterpret_cast<const char*>(values.data()), values.size() * sizeof(T)));
}

std::string HtmlEscape(const std::string& text) {
  std::string out;
  for (char c : text) {
    switch (c) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '"':
        out += "&quot;";
        break;
      default:
        out += c;
    }
  }
  return out;
}

void Validate(const ViewerScene& scene, const std::string& what) {
  const size_t n = scene.confidence.size();
  if (scene.xyz.size() != 3 * n || scene.rgb.size() != 3 * n || scene.image_index.size() != n)
    Fail("viewer: ", what, " has ", n, " confidences but ", scene.xyz.size(),
         " coordinates (3 per point), ", scene.rgb.size(), " colour bytes (3 per point) and ",
         scene.image_index.size(), " image indices");
  const int cameras = static_cast<int>(scene.cameras.size());
  for (size_t i = 0; i < n; ++i) {
    if (scene.image_index[i] < 0 || scene.image_index[i] >= cameras)
      Fail("viewer: ", what, ": point ", i, " has image index ", scene.image_index[i],
           " but there are ", cameras, " cameras");
    if (!std::isfinite(scene.confidence[i]))
      Fail("viewer: ", what, ": point ", i, " has confidence ", scene.confidence[i]);
    for (int k = 0; k < 3; ++k)
      if (!std::isfinite(scene.xyz[3 * i + k]))
        Fail("viewer: ", what, ": point ", i, " has a non-finite coordinate");
  }
  for (int c = 0; c < cameras; ++c) {
    const ViewerCamera& cam = scene.cameras[c];
    if (!(cam.fx > 0) || !(cam.fy > 0) || cam.width <= 0 || cam.height <= 0)
      Fail("viewer: ", what, ": camera ", c, " has focal ", cam.fx, ", ", cam.fy, " and size ",
           cam.width, "x", cam.height, " (all must be positive)");
    for (double v : cam.cam_to_world)
      if (!std::isfinite(v)) Fail("viewer: ", what, ": camera ", c, " has a non-finite pose");
  }
  if (scene.mesh) {
    const ViewerMesh& m = *scene.mesh;
    const size_t vertices = m.xyz.size() / 3;
    if (m.xyz.size() != 3 * vertices || m.rgb.size() != 3 * vertices || m.triangles.size() % 3)
      Fail("viewer: ", what, ": the mesh has ", m.xyz.size(), " coordinates, ", m.rgb.size(),
           " colour bytes (3 per vertex each) and ", m.triangles.size(),
           " triangle indices (3 per triangle)");
    for (float v : m.xyz)
      if (!std::isfinite(v)) Fail("viewer: ", what, ": a mesh vertex has a non-finite coordinate");
    for (size_t t = 0; t < m.triangles.size(); ++t)
      if (m.triangles[t] >= vertices)
        Fail("viewer: ", what, ": mesh triangle ", t / 3, " names vertex ", m.triangles[t], " of ",
             vertices);
  }
}

// The points of each image in one block, most confident first, so that the page draws those above
// any threshold as a prefix of the image's block.
json SceneJson(const ViewerScene& scene, const std::string& name, size_t max_points) {
  Validate(scene, name.empty() ? std::string("scene") : "scene \"" + name + "\"");
  const std::vector<size_t> kept = detail::SubsampleIndices(scene.num_points(), max_points);
  std::vector<size_t> order = kept;
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) {
    if (scene.image_index[a] != scene.image_index[b])
      return scene.image_index[a] < scene.image_index[b];
    return scene.confidence[a] > scene.confidence[b];
  });
  std::vector<float> xyz, conf;
  std::vector<uint8_t> rgb;
  xyz.reserve(3 * order.size());
  rgb.reserve(3 * order.size());
  conf.reserve(order.size());
  std::vector<size_t> counts(scene.cameras.size(), 0);
  for (size_t i : order) {
    xyz.insert(xyz.end(), scene.xyz.begin() + 3 * i, scene.xyz.begin() + 3 * i + 3);
    rgb.insert(rgb.end(), scene.rgb.begin() + 3 * i, scene.rgb.begin() + 3 * i + 3);
    conf.push_back(scene.confidence[i]);
    ++counts[scene.image_index[i]];
  }
  json cameras = json::array();
  for (const ViewerCamera& c : scene.cameras) {
    cameras.push_back({{"name", c.name},
                       {"camToWorld", c.cam_to_world},
                       {"fx", c.fx},
                       {"fy", c.fy},
                       {"cx", c.cx},
                       {"cy", c.cy},
                       {"width", c.width},
                       {"height", c.height},
                       {"thumbnail", detail::EncodeBase64(c.thumbnail_jpeg)}});
  }
  json out = {{"name", name},
              {"pointsTotal", scene.num_points()},
              {"imageCounts", counts},
              {"cameras", std::move(cameras)},
              {"run", scene.run_info.is_null() ? json::object() : scene.run_info},
              {"xyz", Base64Of(xyz)},
              {"rgb", Base64Of(rgb)},
              {"conf", Base64Of(conf)},
              {"mesh", nullptr}};
  if (scene.mesh)
    out["mesh"] = {{"xyz", Base64Of(scene.mesh->xyz)},
                   {"rgb", Base64Of(scene.mesh->rgb)},
                   {"triangles", Base64Of(scene.mesh->triangles)}};
  return out;
}

json CloudJson(const PointCloud& cloud, size_t max_points) {
  const size_t n = cloud.xyz.size() / 3;
  if (cloud.xyz.size() != 3 * n || (!cloud.rgb.empty() && cloud.rgb.size() != 3 * n))
    Fail("viewer: the ground-truth cloud has ", cloud.xyz.size(), " coordinates and ",
         cloud.rgb.size(), " colour bytes (3 per point each, or no colours)");
  std::vector<float> xyz;
  std::vector<uint8_t> rgb;
  for (size_t i : detail::SubsampleIndices(n, max_points)) {
    for (int k = 0; k < 3; ++k) {
      if (!std::isfinite(cloud.xyz[3 * i + k]))
        Fail("viewer: ground-truth point ", i, " has a non-finite coordinate");
      xyz.push_back(cloud.xyz[3 * i + k]);
      if (!cloud.rgb.empty()) rgb.push_back(cloud.rgb[3 * i + k]);
    }
  }
  return {{"pointsTotal", n}, {"xyz", Base64Of(xyz)}, {"rgb", Base64Of(rgb)}};
}

// Every embedded module as <textarea data-module="NAME">text</textarea>, which the page turns into
// an import map of blob URLs. In a textarea (RCDATA) the parser decodes &amp; and &lt; back; it
// also turns CR into LF, which JavaScript treats alike. The same for every page.
const std::string& ModuleTextareas() {
  static const std::string html = [] {
    std::string out;
    for (const detail::Asset& a : detail::Assets()) {
      if (!a.module) continue;
      out += "<textarea data-module=\"" + HtmlEscape(a.name) + "\">";
      out += HtmlEscape(std::string(a.bytes));
      out += "</textarea>";
    }
    return out;
  }();
  return html;
}

void ReplaceOnce(std::string& text, const std::string& placeholder, const std::string& value) {
  const size_t at = text.find(placeholder);
  if (at == std::string::npos) Fail("viewer: the page template has no ", placeholder);
  text.replace(at, placeholder.size(), value);
}

std::string Page(json data, const std::string& title) {
  std::string html(detail::AssetBytes("page.html"));
  // In reverse order of the placeholders in the template (TITLE, MODULES, DATA), so that the first
  // match of each is the template's own even when an inserted value holds the text of a
  // placeholder. Invalid UTF-8 in names or run info is replaced rather than failing the export.
  ReplaceOnce(html, "{{DATA}}",
              detail::EscapeForScript(data.dump(-1, ' ', false, json::error_handler_t::replace)));
  ReplaceOnce(html, "{{MODULES}}", ModuleTextareas());
  ReplaceOnce(html, "{{TITLE}}", HtmlEscape(title));
  return html;
}

json PageJson(const ViewerOptions& options, const std::string& kind) {
  if (!std::isfinite(options.conf_threshold))
    Fail("viewer: confidence threshold ", options.conf_threshold, " is not finite");
  return {{"version", 1},           {"kind", kind},
          {"title", options.title}, {"threshold", options.conf_threshold},
          {"metrics", nullptr},     {"groundTruth", nullptr}};
}

}  // namespace

size_t PointsAbove(const ViewerScene& scene, double threshold) {
  // In float32, as LibTorch compares a float tensor with a scalar (the exports' masks).
  const float t = static_cast<float>(threshold);
  return static_cast<size_t>(std::count_if(scene.confidence.begin(), scene.confidence.end(),
                                           [&](float c) { return c > t; }));
}

std::string ViewerHtml(const ViewerScene& scene, const ViewerOptions& options) {
  json data = PageJson(options, "viewer");
  data["scenes"] = json::array({SceneJson(scene, "", options.max_points)});
  return Page(std::move(data), options.title);
}

void WriteViewerHtml(const std::string& path, const ViewerScene& scene,
                     const ViewerOptions& options) {
  WriteFileAtomic(path, ViewerHtml(scene, options));
}

std::string ComparisonHtml(const ComparisonPage& page, const ViewerOptions& options) {
  if (page.scenes.empty()) Fail("viewer: a comparison page needs at least one scene");
  json data = PageJson(options, "comparison");
  data["scenes"] = json::array();
  for (const NamedScene& s : page.scenes) {
    if (!s.scene) Fail("viewer: comparison scene \"", s.name, "\" is null");
    data["scenes"].push_back(SceneJson(*s.scene, s.name, options.max_points));
  }
  if (!page.metrics.columns.empty()) {
    json rows = json::array();
    for (size_t r = 0; r < page.metrics.rows.size(); ++r) {
      const auto& row = page.metrics.rows[r];
      if (row.size() != page.metrics.columns.size())
        Fail("viewer: metric row ", r, " has ", row.size(), " cells for ",
             page.metrics.columns.size(), " columns");
      json cells = json::array();
      for (const MetricCell& c : row) {
        if (const auto* number = std::get_if<double>(&c))
          cells.push_back(std::isfinite(*number) ? json(*number) : json(std::to_string(*number)));
        else
          cells.push_back(std::get<std::string>(c));
      }
      rows.push_back(std::move(cells));
    }
    data["metrics"] = {{"columns", page.metrics.columns}, {"rows", std::move(rows)}};
  }
  if (page.ground_truth) data["groundTruth"] = CloudJson(*page.ground_truth, options.max_points);
  return Page(std::move(data), options.title);
}

void WriteComparisonHtml(const std::string& path, const ComparisonPage& page,
                         const ViewerOptions& options) {
  WriteFileAtomic(path, ComparisonHtml(page, options));
}

std::string LinksHtml(const std::string& title, const std::vector<PageLink>& links) {
  std::string html = "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>" +
                     HtmlEscape(title) +
                     "</title><style>body{font-family:sans-serif;margin:2em}"
                     "pre{background:#f4f4f4;padding:.6em}</style></head><body>\n<h1>" +
                     HtmlEscape(title) + "</h1>\n";
  for (const PageLink& link : links) {
    html +=
        "<h2><a href=\"" + HtmlEscape(link.href) + "\">" + HtmlEscape(link.label) + "</a></h2>\n";
    if (!link.caption.empty()) html += "<pre>" + HtmlEscape(link.caption) + "</pre>\n";
  }
  return html + "</body></html>\n";
}

void WriteLinksHtml(const std::string& path, const std::string& title,
                    const std::vector<PageLink>& links) {
  WriteFileAtomic(path, LinksHtml(title, links));
}

std::string FindPage(const std::string& dir) {
  namespace fs = std::filesystem;
  for (const char* name : {"index.html", "viewer.html"}) {
    const fs::path page = fs::path(dir) / name;
    if (fs::is_regular_file(page)) return fs::absolute(page).lexically_normal().string();
  }
  Fail(dir, ": no viewer.html or index.html (written by reconstruct, align and demo)");
}

void OpenInBrowser(const std::string& path) {
  pid_t pid = 0;
  char* argv[] = {const_cast<char*>("xdg-open"), const_cast<char*>(path.c_str()), nullptr};
  if (posix_spawnp(&pid, "xdg-open", nullptr, nullptr, argv, environ) != 0)
    Fail("cannot open a browser (no xdg-open): open ", path, " yourself");
}

}  // namespace test3r::viewer
