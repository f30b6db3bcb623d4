// The ray caster: nearest hit among the room (from inside), yawed boxes and spheres, Lambert +
// Blinn-Phong shading from one point light with optional hard shadows, solid 3-D textures.

#include <algorithm>
#include <cmath>
#include <limits>

#include "test3r/synth/random.h"
#include "test3r/synth/synth.h"
#include "test3r/util/error.h"

namespace test3r::synth {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

Vec3 Add(const Vec3& a, const Vec3& b) { return {a[0] + b[0], a[1] + b[1], a[2] + b[2]}; }
Vec3 Sub(const Vec3& a, const Vec3& b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
Vec3 Mul(const Vec3& a, double s) { return {a[0] * s, a[1] * s, a[2] * s}; }
double Dot(const Vec3& a, const Vec3& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
Vec3 Normalized(const Vec3& v) { return Mul(v, 1.0 / std::sqrt(Dot(v, v))); }
Vec3 Lerp(const Vec3& a, const Vec3& b, double t) { return Add(a, Mul(Sub(b, a), t)); }

double Smooth(double t) { return t * t * (3 - 2 * t); }

double Lattice(int64_t x, int64_t y, int64_t z, uint32_t seed) {
  uint64_t h =
      Mix64(static_cast<uint64_t>(x) * 0x8da6b343ull ^ static_cast<uint64_t>(y) * 0xd8163841ull ^
            static_cast<uint64_t>(z) * 0xcb1ab31full ^ seed);
  return static_cast<double>(h >> 11) * 0x1.0p-53;
}

// Trilinear value noise in [0, 1].
double ValueNoise(const Vec3& p, uint32_t seed) {
  const double fx = std::floor(p[0]), fy = std::floor(p[1]), fz = std::floor(p[2]);
  const int64_t x = static_cast<int64_t>(fx), y = static_cast<int64_t>(fy),
                z = static_cast<int64_t>(fz);
  const double tx = Smooth(p[0] - fx), ty = Smooth(p[1] - fy), tz = Smooth(p[2] - fz);
  double c[2][2][2];
  for (int i = 0; i < 2; ++i) {
    for (int j = 0; j < 2; ++j) {
      for (int k = 0; k < 2; ++k) c[i][j][k] = Lattice(x + i, y + j, z + k, seed);
    }
  }
  auto lerp = [](double a, double b, double t) { return a + (b - a) * t; };
  const double x00 = lerp(c[0][0][0], c[1][0][0], tx), x10 = lerp(c[0][1][0], c[1][1][0], tx);
  const double x01 = lerp(c[0][0][1], c[1][0][1], tx), x11 = lerp(c[0][1][1], c[1][1][1], tx);
  return lerp(lerp(x00, x10, ty), lerp(x01, x11, ty), tz);
}

double Fbm(const Vec3& p, uint32_t seed) {
  double sum = 0, amp = 0.5;
  Vec3 q = p;
  for (int o = 0; o < 4; ++o) {
    sum += amp * ValueNoise(q, seed + o);
    q = Mul(q, 2.03);
    amp *= 0.5;
  }
  return sum / 0.9375;
}

// Albedo at texture-space point p (metres, in the object's frame).
Vec3 Albedo(const Material& m, const Vec3& p) {
  const Vec3 q = Mul(p, 1.0 / m.scale);
  switch (m.pattern) {
    case Pattern::kSolid:
      return m.colour_a;
    case Pattern::kChecker: {
      const int64_t s = static_cast<int64_t>(std::floor(q[0])) +
                        static_cast<int64_t>(std::floor(q[1])) +
                        static_cast<int64_t>(std::floor(q[2]));
      return (s & 1) ? m.colour_b : m.colour_a;
    }
    case Pattern::kStripes:
      return std::sin(Dot(q, m.axis) * 3.14159265358979) > 0 ? m.colour_a : m.colour_b;
    case Pattern::kTiles: {  // grout lines between square tiles
      auto line = [](double v) {
        const double f = v - std::floor(v);
        return f < 0.06 || f > 0.94;
      };
      return (line(q[0]) || line(q[1]) || line(q[2])) ? m.colour_b : m.colour_a;
    }
    case Pattern::kNoise:
      return Lerp(m.colour_a, m.colour_b, Fbm(q, m.noise_seed));
    case Pattern::kMarble: {
      const double t = 0.5 + 0.5 * std::sin(3.0 * Dot(q, m.axis) + 6.0 * Fbm(q, m.noise_seed));
      return Lerp(m.colour_a, m.colour_b, t);
    }
    case Pattern::kGradient: {
      const double t = 0.5 + 0.5 * std::sin(0.8 * Dot(q, m.axis));
      return Lerp(m.colour_a, m.colour_b, t);
    }
    case Pattern::kRings: {
      const Vec3 along = Mul(m.axis, Dot(q, m.axis));
      const Vec3 radial = Sub(q, along);
      const double r = std::sqrt(Dot(radial, radial)) + 0.4 * Fbm(q, m.noise_seed);
      return (r - std::floor(r)) < 0.5 ? m.colour_a : m.colour_b;
    }
  }
  return m.colour_a;
}

struct Hit {
  double t = kInf;
  Vec3 normal{0, 1, 0};
  Vec3 local{0, 0, 0};  // texture-space point
  const Material* material = nullptr;
};

// A box with its yaw's cosine and sine and a bounding radius, computed once per render.
struct PreparedBox {
  const Box* box;
  double c, s, radius2;
};

struct PreparedScene {
  const SceneSpec* spec;
  std::vector<PreparedBox> boxes;
};

PreparedScene Prepare(const SceneSpec& s) {
  PreparedScene p{&s, {}};
  for (const Box& b : s.boxes) {
    p.boxes.push_back({&b, std::cos(b.yaw), std::sin(b.yaw), Dot(b.half, b.half)});
  }
  return p;
}

// Slab test of a yawed box; updates `hit` when nearer. Only t in (t_min, hit->t) counts.
void IntersectBox(const PreparedBox& pb, const Vec3& o, const Vec3& d, double t_min, Hit* hit) {
  const Box& b = *pb.box;
  const double c = pb.c, s = pb.s;
  // Bounding sphere first: most rays miss most boxes.
  const Vec3 oc = Sub(o, b.centre);
  const double dd = Dot(d, d), bq = Dot(oc, d), cq = Dot(oc, oc) - pb.radius2;
  if (cq > 0 && (bq > 0 || bq * bq < dd * cq)) return;
  // World -> box frame: rotate by -yaw about y.
  const Vec3& po = oc;
  const Vec3 lo{c * po[0] - s * po[2], po[1], s * po[0] + c * po[2]};
  const Vec3 ld{c * d[0] - s * d[2], d[1], s * d[0] + c * d[2]};
  double t0 = -kInf, t1 = kInf;
  int axis0 = 0;
  double sign0 = 1;
  for (int a = 0; a < 3; ++a) {
    if (ld[a] == 0) {
      if (lo[a] < -b.half[a] || lo[a] > b.half[a]) return;
      continue;
    }
    double ta = (-b.half[a] - lo[a]) / ld[a], tb = (b.half[a] - lo[a]) / ld[a];
    double sign = -1;
    if (ta > tb) {
      std::swap(ta, tb);
      sign = 1;
    }
    if (ta > t0) {
      t0 = ta;
      axis0 = a;
      sign0 = sign;
    }
    t1 = std::min(t1, tb);
    if (t0 > t1) return;
  }
  if (t0 <= t_min || t0 >= hit->t) return;
  Vec3 ln{0, 0, 0};
  ln[axis0] = sign0;
  hit->t = t0;
  hit->normal = {c * ln[0] + s * ln[2], ln[1], -s * ln[0] + c * ln[2]};  // back to the world
  hit->local = Add(lo, Mul(ld, t0));
  hit->material = &b.material;
}

void IntersectSphere(const Sphere& sp, const Vec3& o, const Vec3& d, double t_min, Hit* hit) {
  const Vec3 oc = Sub(o, sp.centre);
  const double a = Dot(d, d), b = Dot(oc, d), c = Dot(oc, oc) - sp.radius * sp.radius;
  const double disc = b * b - a * c;
  if (disc < 0) return;
  const double t = (-b - std::sqrt(disc)) / a;
  if (t <= t_min || t >= hit->t) return;
  hit->t = t;
  hit->local = Add(oc, Mul(d, t));
  hit->normal = Mul(hit->local, 1.0 / sp.radius);
  hit->material = &sp.material;
}

// The room seen from inside: the nearest wall the ray leaves through.
void IntersectRoom(const SceneSpec& s, const Vec3& o, const Vec3& d, Hit* hit) {
  static const int kWall[3][2] = {{2, 3}, {0, 1}, {4, 5}};  // axis -> (min wall, max wall)
  for (int a = 0; a < 3; ++a) {
    if (d[a] == 0) continue;
    const bool up = d[a] > 0;
    const double t = ((up ? s.room_max[a] : s.room_min[a]) - o[a]) / d[a];
    if (t > 0 && t < hit->t) {
      hit->t = t;
      hit->normal = {0, 0, 0};
      hit->normal[a] = up ? -1 : 1;
      hit->local = Add(o, Mul(d, t));
      hit->material = &s.walls[kWall[a][up ? 1 : 0]];
    }
  }
}

Hit Trace(const PreparedScene& p, const Vec3& o, const Vec3& d) {
  Hit hit;
  IntersectRoom(*p.spec, o, d, &hit);
  for (const PreparedBox& b : p.boxes) IntersectBox(b, o, d, 0, &hit);
  for (const Sphere& sp : p.spec->spheres) IntersectSphere(sp, o, d, 0, &hit);
  return hit;
}

// Whether an object blocks the segment p -> light (the room cannot: the light is inside it).
bool Occluded(const PreparedScene& s, const Vec3& p, const Vec3& to_light) {
  Hit hit;
  hit.t = 1;
  for (const PreparedBox& b : s.boxes) {
    IntersectBox(b, p, to_light, 1e-6, &hit);
    if (hit.material != nullptr) return true;
  }
  for (const Sphere& sp : s.spec->spheres) IntersectSphere(sp, p, to_light, 1e-6, &hit);
  return hit.material != nullptr;
}

Vec3 Shade(const PreparedScene& prepared, const Vec3& o, const Vec3& d, const Hit& hit) {
  const SceneSpec& s = *prepared.spec;
  const Material& m = *hit.material;
  Vec3 n = hit.normal;
  if (Dot(n, d) > 0) n = Mul(n, -1);
  const Vec3 p = Add(o, Mul(d, hit.t));
  const Vec3 albedo = Albedo(m, hit.local);
  const Vec3 to_light = Sub(s.light, p);
  const double dist2 = Dot(to_light, to_light);
  const Vec3 l = Mul(to_light, 1.0 / std::sqrt(dist2));
  double lit = std::max(0.0, Dot(n, l)) * s.light_power * 6.0 / (3.0 + dist2);
  if (lit > 0 && s.shadows && Occluded(prepared, Add(p, Mul(n, 1e-4)), to_light)) lit = 0;
  double spec = 0;
  if (lit > 0 && m.specular > 0) {
    const Vec3 h = Normalized(Sub(l, Normalized(d)));
    spec = m.specular * std::pow(std::max(0.0, Dot(n, h)), m.shininess) * std::min(1.0, lit);
  }
  Vec3 c;
  for (int k = 0; k < 3; ++k) {
    c[k] = albedo[k] * (s.ambient + (1 - s.ambient) * lit) * s.light_colour[k] +
           spec * s.light_colour[k];
  }
  return c;
}

uint8_t ToSrgb8(double linear) {
  const double v = std::pow(std::clamp(linear, 0.0, 1.0), 1 / 2.2);
  return static_cast<uint8_t>(std::lround(255.0 * v));
}

}  // namespace

View RenderView(const SceneSpec& scene, const Camera& cam, int width, int height, int antialias) {
  if (width <= 0 || height <= 0 || antialias <= 0 || antialias > 8) {
    Fail("bad render size ", width, "x", height, " or antialias ", antialias, " (1..8)");
  }
  View view;
  view.camera = cam;
  view.rgb.create(height, width, CV_8UC3);
  view.depth.create(height, width, CV_32FC1);
  const Pose& m = cam.cam_to_world;
  const Vec3 origin{m[3], m[7], m[11]};
  auto ray = [&](double u, double v) {  // unnormalised: its camera-frame z is 1
    const double x = (u - cam.cx) / cam.fx, y = (v - cam.cy) / cam.fy;
    return Vec3{m[0] * x + m[1] * y + m[2], m[4] * x + m[5] * y + m[6],
                m[8] * x + m[9] * y + m[10]};
  };
  const PreparedScene prepared = Prepare(scene);
  const double step = 1.0 / antialias;
  for (int j = 0; j < height; ++j) {
    auto* rgb = view.rgb.ptr<uint8_t>(j);
    auto* depth = view.depth.ptr<float>(j);
    for (int i = 0; i < width; ++i) {
      const Vec3 centre = ray(i, j);
      depth[i] = static_cast<float>(Trace(prepared, origin, centre).t);
      Vec3 sum{0, 0, 0};
      for (int a = 0; a < antialias; ++a) {
        for (int b = 0; b < antialias; ++b) {
          const Vec3 d = ray(i - 0.5 + (b + 0.5) * step, j - 0.5 + (a + 0.5) * step);
          const Hit hit = Trace(prepared, origin, d);
          sum = Add(sum, Shade(prepared, origin, d, hit));
        }
      }
      const double w = 1.0 / (antialias * antialias);
      for (int k = 0; k < 3; ++k) rgb[3 * i + k] = ToSrgb8(sum[k] * w);
    }
  }
  return view;
}

}  // namespace test3r::synth
