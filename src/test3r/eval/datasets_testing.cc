// The writers of datasets_testing.h (a *_testing.cc: built into the test-support library only).

#include "test3r/eval/datasets_testing.h"

#include <cmath>
#include <cstring>
#include <filesystem>
#include <functional>
#include <limits>
#include <opencv2/imgcodecs.hpp>

#include "test3r/eval/datasets.h"
#include "test3r/util/fs.h"

namespace fs = std::filesystem;

namespace test3r::eval::testing {

namespace {

// A textured colour image (BGR for imwrite) so that resampling is not trivially exact.
cv::Mat Pattern(int w, int h, int seed) {
  cv::Mat m(h, w, CV_8UC3);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      m.at<cv::Vec3b>(y, x) = cv::Vec3b(static_cast<uchar>((x * 3 + seed * 40) & 255),
                                        static_cast<uchar>((y * 5) & 255),
                                        static_cast<uchar>(((x ^ y) + seed * 17) & 255));
    }
  }
  return m;
}

void Write(const fs::path& path, const std::string& bytes) {
  fs::create_directories(path.parent_path());
  WriteFileAtomic(path.string(), bytes);
}

void WriteImage(const fs::path& path, const cv::Mat& image) {
  fs::create_directories(path.parent_path());
  if (!cv::imwrite(path.string(), image)) throw std::runtime_error("imwrite " + path.string());
}

std::string PoseText(double tx) {
  return "1 0 0 " + std::to_string(tx) + "\n0 1 0 0\n0 0 1 0\n0 0 0 1\n";
}

// Just enough of pickle protocol 4 to write rmvd's sample lists the way Python does: classes by
// GLOBAL, objects by NEWOBJ + BUILD of their __dict__, numpy arrays by _reconstruct + BUILD.
class PickleWriter {
 public:
  PickleWriter() : out_("\x80\x04", 2) {}
  void Op(char c) { out_ += c; }
  void Str(const std::string& s) {
    out_ += '\x8c';
    out_ += static_cast<char>(s.size());
    out_ += s;
  }
  void Int(int v) {
    out_ += 'J';
    for (int i = 0; i < 4; ++i)
      out_ += static_cast<char>((static_cast<uint32_t>(v) >> (8 * i)) & 255);
  }
  void Float(double d) {
    uint64_t u;
    std::memcpy(&u, &d, 8);
    out_ += 'G';
    for (int i = 7; i >= 0; --i) out_ += static_cast<char>((u >> (8 * i)) & 255);
  }
  void Bytes(const std::string& b) {
    out_ += 'B';
    for (int i = 0; i < 4; ++i) out_ += static_cast<char>((b.size() >> (8 * i)) & 255);
    out_ += b;
  }
  void Global(const std::string& module, const std::string& name) {
    out_ += 'c' + module + '\n' + name + '\n';
  }
  // cls() with __dict__ = {key: value...}: `items` pushes key, value pairs.
  void Object(const std::string& module, const std::string& cls,
              const std::function<void()>& items) {
    Global(module, cls);
    Op(')');
    Op('\x81');
    Op('}');
    Op('(');
    items();
    Op('u');
    Op('b');
  }
  void Dict(const std::function<void()>& items) {
    Op('}');
    Op('(');
    items();
    Op('u');
  }
  void List(const std::function<void()>& items) {
    Op(']');
    Op('(');
    items();
    Op('e');
  }
  void FloatArray(const std::vector<float>& values, int rows, int cols) {
    Global("numpy.core.multiarray", "_reconstruct");
    Global("numpy", "ndarray");
    Int(0);
    Op('\x85');
    Bytes("b");
    Op('\x87');
    Op('R');
    Op('(');
    Int(1);
    Int(rows);
    Int(cols);
    Op('\x86');
    Global("numpy", "dtype");
    Str("f4");
    Op('\x89');
    Op('\x88');
    Op('\x87');
    Op('R');
    Op('(');
    Int(3);
    Str("<");
    Op('N');
    Op('N');
    Op('N');
    Int(-1);
    Int(-1);
    Int(0);
    Op('t');
    Op('b');
    Op('\x89');
    Bytes(std::string(reinterpret_cast<const char*>(values.data()), 4 * values.size()));
    Op('t');
    Op('b');
  }
  std::string Finish() { return out_ + '.'; }

 private:
  std::string out_;
};

struct Sample {
  std::string name, base, depth;
  std::vector<std::string> images;
};

std::string SampleList(const std::string& module, const std::string& prefix,
                       const std::vector<Sample>& samples, bool depth_range) {
  PickleWriter w;
  const std::vector<float> eye4 = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
  const std::vector<float> k = {100, 0, 80, 0, 100, 60, 0, 0, 1};
  w.List([&] {
    for (const Sample& s : samples) {
      w.Object(module, prefix + "Sample", [&] {
        w.Str("name");
        w.Str(s.name);
        w.Str("base");
        w.Str(s.base);
        w.Str("data");
        w.Dict([&] {
          w.Str("images");
          w.List([&] {
            for (const std::string& im : s.images) {
              w.Object(module, prefix + "Image", [&] {
                w.Str("path");
                w.Str(im);
              });
            }
          });
          w.Str("depth");
          w.Object(module, prefix + "Depth", [&] {
            w.Str("path");
            w.Str(s.depth);
          });
          w.Str("poses");
          w.List([&] {
            for (size_t i = 0; i < s.images.size(); ++i) w.FloatArray(eye4, 4, 4);
          });
          w.Str("intrinsics");
          w.List([&] {
            for (size_t i = 0; i < s.images.size(); ++i) w.FloatArray(k, 3, 3);
          });
          w.Str("keyview_idx");
          w.Int(0);
          if (depth_range) {
            w.Str("depth_range");
            w.Float(0.425);
            w.Float(0.935);
            w.Op('\x86');
          }
        });
      });
    }
  });
  return w.Finish();
}

}  // namespace

void WriteSevenScenes(const std::string& root, int frames) {
  const fs::path scene = fs::path(root) / "chess";
  Write(scene / "TestSplit.txt", "sequence1\nsequence3\n");
  Write(scene / "TrainSplit.txt", "sequence2\n");
  Write(fs::path(root) / "README.txt", "not a scene");
  for (const char* seq : {"seq-01", "seq-03"}) {
    for (int f = 0; f < frames; ++f) {
      char stem[32];
      std::snprintf(stem, sizeof(stem), "frame-%06d", f);
      const fs::path base = scene / seq / stem;
      if (f % 200 != 0) {  // only the keyframes are read
        Write(base.string() + ".color.png", "");
        continue;
      }
      WriteImage(base.string() + ".color.png", Pattern(640, 480, f / 200));
      cv::Mat depth(480, 640, CV_16UC1);
      for (int y = 0; y < 480; ++y) {
        for (int x = 0; x < 640; ++x)
          depth.at<uint16_t>(y, x) = static_cast<uint16_t>(1000 + x + y);
      }
      depth.at<uint16_t>(0, 0) = 65535;  // invalid code
      depth.at<uint16_t>(0, 1) = 12000;  // beyond 10 m
      WriteImage(base.string() + ".depth.proj.png", depth);
      Write(base.string() + ".pose.txt", PoseText(0.1 * f / 200));
    }
  }
}

void WriteNrgbd(const std::string& root, int frames) {
  const fs::path scene = fs::path(root) / "kitchen";
  std::string poses;
  for (int f = 0; f < frames; ++f) {
    const std::string i = std::to_string(f);
    WriteImage(scene / "images" / ("img" + i + ".png"), Pattern(640, 480, f));
    cv::Mat depth(480, 640, CV_16UC1, cv::Scalar(2000 + 10 * f));
    WriteImage(scene / "depth" / ("depth" + i + ".png"), depth);
    poses += f == 1 ? "nan nan nan nan\nnan nan nan nan\nnan nan nan nan\nnan nan nan nan\n"
                    : "1 0 0 " + std::to_string(f) + "\n0 0.6 -0.8 0\n0 0.8 0.6 0\n0 0 0 1\n";
  }
  Write(scene / "poses.txt", poses);
}

double DtuDepthMm(double x, double y) { return 600 + 0.5 * x + 0.25 * y; }
double Eth3dDepth(double x, double y) { return 3 + 0.01 * x + 0.02 * y; }

void WriteDtu(const std::string& root) {
  const fs::path scan = fs::path(root) / "scan1";
  for (int v = 0; v < 4; ++v) {
    char name[32];
    std::snprintf(name, sizeof(name), "%08d", v);
    WriteImage(scan / "images" / (std::string(name) + ".png"), Pattern(160, 120, v));
    cv::Mat depth(120, 160, CV_32FC1);
    for (int y = 0; y < 120; ++y) {
      for (int x = 0; x < 160; ++x) depth.at<float>(y, x) = static_cast<float>(DtuDepthMm(x, y));
    }
    depth.at<float>(0, 0) = std::numeric_limits<float>::infinity();
    Write(scan / "gt_depths" / (std::string(name) + ".pfm"), PfmBytes(depth));
  }
  const std::vector<Sample> samples = {
      {"scan1/key000000",
       "scan1",
       "gt_depths/00000000.pfm",
       {"images/00000000.png", "images/00000002.png", "images/00000001.png",
        "images/00000003.png"}},
      {"scan1/key000002",
       "scan1",
       "gt_depths/00000002.pfm",
       {"images/00000002.png", "images/00000000.png", "images/00000001.png"}}};
  Write(fs::path(root) / "dtu.robustmvd.mvd.pickle",
        SampleList("rmvd.data.dtu", "DTU", samples, true));
}

void WriteEth3d(const std::string& root) {
  const fs::path scene = fs::path(root) / "courtyard";
  for (int v = 1; v <= 3; ++v) {
    const std::string name = "DSC_000" + std::to_string(v) + ".JPG";
    WriteImage(scene / "images" / "dslr_images" / name, Pattern(96, 64, v));
    std::vector<float> depth(96 * 64);
    for (int y = 0; y < 64; ++y) {
      for (int x = 0; x < 96; ++x) depth[y * 96 + x] = static_cast<float>(Eth3dDepth(x, y));
    }
    depth[5] = std::numeric_limits<float>::infinity();  // no ground truth
    Write(scene / "ground_truth_depth" / "dslr_images" / name,
          std::string(reinterpret_cast<const char*>(depth.data()), 4 * depth.size()));
  }
  const std::vector<Sample> samples = {
      {"courtyard/key000001",
       "courtyard",
       "ground_truth_depth/dslr_images/DSC_0001.JPG",
       {"images/dslr_images/DSC_0001.JPG", "images/dslr_images/DSC_0002.JPG",
        "images/dslr_images/DSC_0003.JPG"}}};
  Write(fs::path(root) / "eth3d.robustmvd.mvd.pickle",
        SampleList("rmvd.data.eth3d", "ETH3D", samples, false));
}

}  // namespace test3r::eval::testing
