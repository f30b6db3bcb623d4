// Procedural scenes and cameras.

#include <algorithm>
#include <cmath>

#include "test3r/synth/random.h"
#include "test3r/synth/synth.h"
#include "test3r/util/error.h"

namespace test3r::synth {

namespace {

constexpr double kPi = 3.14159265358979323846;
// Objects stand inside this radius around the room centre; cameras stay outside it.
constexpr double kObjectRadius = 1.3;
constexpr double kCameraClearance = 0.4;

Vec3 Hsv(double h, double s, double v) {
  h = (h - std::floor(h)) * 6.0;
  const int sector = static_cast<int>(h) % 6;
  const double f = h - std::floor(h);
  const double p = v * (1 - s), q = v * (1 - s * f), t = v * (1 - s * (1 - f));
  switch (sector) {
    case 0:
      return {v, t, p};
    case 1:
      return {q, v, p};
    case 2:
      return {p, v, t};
    case 3:
      return {p, q, v};
    case 4:
      return {t, p, v};
    default:
      return {v, p, q};
  }
}

Vec3 Normalized(Vec3 v) {
  const double n = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
  return {v[0] / n, v[1] / n, v[2] / n};
}

Vec3 RandomAxis(Rng& rng) {
  for (;;) {
    const Vec3 v{rng.Uniform(-1, 1), rng.Uniform(-1, 1), rng.Uniform(-1, 1)};
    const double n2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
    if (n2 > 0.04 && n2 <= 1) return Normalized(v);
  }
}

Pattern PickPattern(Rng& rng, Style style) {
  struct Weighted {
    Pattern pattern;
    int weight;
  };
  static const std::vector<Weighted> kMixed = {
      {Pattern::kSolid, 1}, {Pattern::kChecker, 2}, {Pattern::kStripes, 2},  {Pattern::kTiles, 2},
      {Pattern::kNoise, 3}, {Pattern::kMarble, 2},  {Pattern::kGradient, 2}, {Pattern::kRings, 1}};
  static const std::vector<Weighted> kPastel = {
      {Pattern::kSolid, 2}, {Pattern::kGradient, 3}, {Pattern::kNoise, 3}};
  static const std::vector<Weighted> kContrast = {
      {Pattern::kChecker, 3}, {Pattern::kStripes, 3}, {Pattern::kTiles, 2}, {Pattern::kRings, 2}};
  const std::vector<Weighted>& table = style == Style::kMixed    ? kMixed
                                       : style == Style::kPastel ? kPastel
                                                                 : kContrast;
  int total = 0;
  for (const Weighted& w : table) total += w.weight;
  int pick = rng.Int(0, total - 1);
  for (const Weighted& w : table) {
    if (pick < w.weight) return w.pattern;
    pick -= w.weight;
  }
  return table.back().pattern;
}

Material RandomMaterial(Rng& rng, Style style) {
  Material m;
  m.pattern = PickPattern(rng, style);
  m.axis = RandomAxis(rng);
  m.noise_seed = static_cast<uint32_t>(rng.Next());
  const double hue = rng.Uniform();
  switch (style) {
    case Style::kMixed:
      m.scale = rng.Uniform(0.08, 0.5);
      m.colour_a = Hsv(hue, rng.Uniform(0.2, 0.8), rng.Uniform(0.3, 0.9));
      m.colour_b = Hsv(hue + rng.Uniform(-0.3, 0.3), rng.Uniform(0.1, 0.8), rng.Uniform(0.1, 0.9));
      m.specular = rng.Chance(0.4) ? rng.Uniform(0.05, 0.3) : 0.0;
      m.shininess = rng.Uniform(8, 64);
      break;
    case Style::kPastel:
      m.scale = rng.Uniform(0.4, 1.5);
      m.colour_a = Hsv(hue, rng.Uniform(0.05, 0.25), rng.Uniform(0.7, 0.92));
      m.colour_b =
          Hsv(hue + rng.Uniform(-0.05, 0.05), rng.Uniform(0.05, 0.25), rng.Uniform(0.62, 0.98));
      break;
    case Style::kContrast:
      m.scale = rng.Uniform(0.05, 0.25);
      m.colour_a = Hsv(hue, rng.Uniform(0.8, 1.0), rng.Uniform(0.75, 1.0));
      m.colour_b = rng.Chance(0.5) ? Hsv(hue + 0.5, rng.Uniform(0.8, 1.0), rng.Uniform(0.7, 1.0))
                                   : Hsv(hue, 0.2, rng.Uniform(0.03, 0.12));
      m.specular = rng.Uniform(0.3, 0.6);
      m.shininess = rng.Uniform(32, 128);
      break;
  }
  return m;
}

// A box standing on the floor (or on another box) whose footprint fits in the object disc and
// does not overlap earlier footprints (their bounding circles).
struct Footprint {
  double x, z, r;
};

bool Place(Rng& rng, double radius, const std::vector<Footprint>& taken, double* x, double* z) {
  for (int attempt = 0; attempt < 40; ++attempt) {
    const double a = rng.Uniform(0, 2 * kPi);
    const double d = std::sqrt(rng.Uniform()) * std::max(0.0, kObjectRadius - radius);
    const double px = d * std::cos(a), pz = d * std::sin(a);
    bool free = true;
    for (const Footprint& f : taken) {
      if (std::hypot(px - f.x, pz - f.z) < radius + f.r + 0.05) free = false;
    }
    if (free) {
      *x = px;
      *z = pz;
      return true;
    }
  }
  return false;
}

}  // namespace

Style ParseStyle(const std::string& name) {
  if (name == "mixed") return Style::kMixed;
  if (name == "pastel") return Style::kPastel;
  if (name == "contrast") return Style::kContrast;
  Fail("unknown synthetic style '", name, "' (expected mixed, pastel or contrast)");
}

std::string StyleName(Style style) {
  switch (style) {
    case Style::kMixed:
      return "mixed";
    case Style::kPastel:
      return "pastel";
    case Style::kContrast:
      return "contrast";
  }
  return "mixed";
}

SceneSpec MakeScene(uint64_t seed, int index, Style style) {
  Rng rng(Mix64(seed) ^ Mix64(0x5ce0e000ull + static_cast<uint64_t>(index)));
  SceneSpec s;
  // Half sizes up to 3.25 m keep every depth under 7Scenes' 10 m validity limit.
  const double hx = rng.Uniform(2.25, 3.25), hz = rng.Uniform(2.25, 3.25);
  const double height = rng.Uniform(2.5, 3.1);
  s.room_min = {-hx, 0, -hz};
  s.room_max = {hx, height, hz};
  for (Material& m : s.walls) m = RandomMaterial(rng, style);
  s.walls[1].pattern = style == Style::kContrast ? s.walls[1].pattern : Pattern::kSolid;

  std::vector<Footprint> taken;
  const int boxes = rng.Int(3, 6);
  for (int i = 0; i < boxes; ++i) {
    Box b;
    b.half = {rng.Uniform(0.15, 0.5), rng.Uniform(0.15, 0.6), rng.Uniform(0.15, 0.5)};
    b.yaw = rng.Uniform(0, kPi / 2);
    b.material = RandomMaterial(rng, style);
    const double r = std::hypot(b.half[0], b.half[2]);
    double x, z;
    if (!Place(rng, r, taken, &x, &z)) continue;
    taken.push_back({x, z, r});
    b.centre = {x, b.half[1], z};
    s.boxes.push_back(b);
    if (rng.Chance(0.3)) {  // something on top
      Box top;
      const double m = std::min(b.half[0], b.half[2]);
      top.half = {rng.Uniform(0.3, 0.7) * m, rng.Uniform(0.08, 0.25), rng.Uniform(0.3, 0.7) * m};
      top.yaw = rng.Uniform(0, kPi / 2);
      top.material = RandomMaterial(rng, style);
      top.centre = {x, 2 * b.half[1] + top.half[1], z};
      s.boxes.push_back(top);
    }
  }
  const int spheres = rng.Int(1, 3);
  for (int i = 0; i < spheres; ++i) {
    Sphere sp;
    sp.radius = rng.Uniform(0.15, 0.4);
    sp.material = RandomMaterial(rng, style);
    double x, z;
    if (!Place(rng, sp.radius, taken, &x, &z)) continue;
    taken.push_back({x, z, sp.radius});
    sp.centre = {x, sp.radius, z};
    s.spheres.push_back(sp);
  }
  // Panels on the walls (pictures, doors), so that the background has structure too.
  const int panels = rng.Int(2, 4);
  for (int i = 0; i < panels; ++i) {
    Box p;
    const int wall = rng.Int(0, 3);
    const double w = rng.Uniform(0.4, 1.2), h = rng.Uniform(0.4, 1.0), t = 0.02;
    const double along = rng.Uniform(-1.0, 1.0);
    const double y = rng.Uniform(0.9, std::min(1.8, height - h / 2 - 0.1));
    p.material = RandomMaterial(rng, style);
    p.yaw = 0;
    if (wall < 2) {  // -x / +x
      const double x = wall == 0 ? -hx + t : hx - t;
      p.centre = {x, y, along * (hz - w / 2 - 0.1)};
      p.half = {t, h / 2, w / 2};
    } else {
      const double z = wall == 2 ? -hz + t : hz - t;
      p.centre = {along * (hx - w / 2 - 0.1), y, z};
      p.half = {w / 2, h / 2, t};
    }
    s.boxes.push_back(p);
  }

  s.light = {rng.Uniform(-0.6, 0.6) * hx, height - 0.25, rng.Uniform(-0.6, 0.6) * hz};
  switch (style) {
    case Style::kMixed:
      s.ambient = 0.25;
      s.shadows = true;
      s.light_power = 1.0;
      s.light_colour = Hsv(rng.Uniform(0.05, 0.6), rng.Uniform(0, 0.15), 1.0);
      break;
    case Style::kPastel:
      s.ambient = 0.65;
      s.shadows = false;
      s.light_power = 0.6;
      s.light_colour = Hsv(0.1, 0.1, 1.0);
      break;
    case Style::kContrast:
      s.ambient = 0.08;
      s.shadows = true;
      s.light_power = 1.4;
      s.light_colour = {1, 1, 1};
      break;
  }
  s.focus = {0, rng.Uniform(0.3, 0.7), 0};
  return s;
}

std::vector<Camera> MakeCameras(const SceneSpec& scene, uint64_t seed, int index,
                                const SynthOptions& options) {
  if (options.width <= 0 || options.height <= 0) {
    Fail("image size ", options.width, "x", options.height, " must be positive");
  }
  if (!(options.focal_min > 0) || !(options.focal_max >= options.focal_min)) {
    Fail("focal range ", options.focal_min, ",", options.focal_max,
         " must be positive and ordered (units of the image width)");
  }
  Rng rng(Mix64(seed + 0x6a09e667f3bcc909ull) ^
          Mix64(0xca3e0000ull + static_cast<uint64_t>(index)));
  const double f = rng.Uniform(options.focal_min, options.focal_max) * options.width;
  const double r_min = kObjectRadius + kCameraClearance;
  const double r_max =
      std::max(r_min, std::min(scene.room_max[0], scene.room_max[2]) - 0.35);  // inside the walls
  const double y_max = std::min(2.0, scene.room_max[1] - 0.4);
  const double azimuth = rng.Uniform(0, 2 * kPi);
  const double spread = rng.Uniform(40, 100) * kPi / 180;  // the whole arc
  std::vector<Camera> cams;
  for (int v = 0; v < options.views; ++v) {
    const double t = options.views > 1 ? static_cast<double>(v) / (options.views - 1) - 0.5 : 0;
    const double a = azimuth + spread * t + rng.Uniform(-0.05, 0.05);
    const double r = rng.Uniform(r_min, r_max);
    const Vec3 pos{r * std::cos(a), rng.Uniform(1.0, y_max), r * std::sin(a)};
    const Vec3 target{scene.focus[0] + rng.Uniform(-0.3, 0.3), scene.focus[1],
                      scene.focus[2] + rng.Uniform(-0.3, 0.3)};
    const Vec3 fwd = Normalized({target[0] - pos[0], target[1] - pos[1], target[2] - pos[2]});
    // right = forward x up (y up), down = forward x right: OpenCV axes.
    Vec3 right = Normalized({-fwd[2], 0, fwd[0]});
    Vec3 down{fwd[1] * right[2] - fwd[2] * right[1], fwd[2] * right[0] - fwd[0] * right[2],
              fwd[0] * right[1] - fwd[1] * right[0]};
    const double roll = rng.Uniform(-5, 5) * kPi / 180;
    const double c = std::cos(roll), s = std::sin(roll);
    const Vec3 right2{c * right[0] + s * down[0], c * right[1] + s * down[1],
                      c * right[2] + s * down[2]};
    const Vec3 down2{-s * right[0] + c * down[0], -s * right[1] + c * down[1],
                     -s * right[2] + c * down[2]};
    right = right2;
    down = down2;
    Camera cam;
    cam.fx = cam.fy = f;
    cam.cx = options.width / 2.0;
    cam.cy = options.height / 2.0;
    cam.cam_to_world = {right[0], down[0], fwd[0], pos[0], right[1], down[1], fwd[1], pos[1],
                        right[2], down[2], fwd[2], pos[2], 0,        0,       0,      1};
    cams.push_back(cam);
  }
  return cams;
}

}  // namespace test3r::synth
