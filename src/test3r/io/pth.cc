#include "test3r/io/pth.h"

#include <caffe2/serialize/inline_container.h>
#include <torch/torch.h>

#include <filesystem>
#include <fstream>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "test3r/io/pickle.h"
#include "test3r/util/error.h"

namespace test3r::io {

namespace {

std::string FirstLine(const std::string& text) {
  const size_t nl = text.find('\n');
  return EscapeForMessage(nl == std::string::npos ? text : text.substr(0, nl), 200);
}

// The dtype of a legacy typed-storage class (torch.FloatStorage & co.), or nullopt.
std::optional<at::ScalarType> StorageDtype(const PickleValue& cls) {
  if (cls.kind != PickleKind::kGlobal || cls.text != "torch") return std::nullopt;
  static const std::map<std::string, at::ScalarType> kTypes = {
      {"FloatStorage", at::kFloat},
      {"HalfStorage", at::kHalf},
      {"BFloat16Storage", at::kBFloat16},
      {"DoubleStorage", at::kDouble},
      {"LongStorage", at::kLong},
      {"IntStorage", at::kInt},
      {"ShortStorage", at::kShort},
      {"CharStorage", at::kChar},
      {"ByteStorage", at::kByte},
      {"BoolStorage", at::kBool},
      {"ComplexFloatStorage", at::kComplexFloat},
      {"ComplexDoubleStorage", at::kComplexDouble},
      {"UntypedStorage", at::kByte},
  };
  auto it = kTypes.find(cls.name);
  if (it == kTypes.end()) return std::nullopt;
  return it->second;
}

bool IsTensorNode(const PickleValue* v) {
  return v != nullptr && v->kind == PickleKind::kObject && v->callable != nullptr &&
         v->callable->kind == PickleKind::kGlobal && v->callable->text == "torch._utils" &&
         v->callable->name.rfind("_rebuild_", 0) == 0;
}

class PthLoader {
 public:
  explicit PthLoader(const std::string& path) : path_(path) {}

  PthCheckpoint Load() {
    Open();
    if (!Call([&] { return reader_->hasRecord("data.pkl"); })) {
      Fail(path_, ": not a torch.save checkpoint (no data.pkl record)");
    }
    if (Call([&] { return reader_->hasRecord("byteorder"); })) {
      const std::string order = ReadRecordText("byteorder");
      if (order != "little") {
        Fail(path_, ": byteorder '", EscapeForMessage(order), "' is not supported (little only)");
      }
    }
    auto [pkl_ptr, pkl_size] = Call([&] { return reader_->getRecord("data.pkl"); });
    const Pickle pickle = Unpickle(pkl_ptr.get(), pkl_size, path_ + ":data.pkl");
    const PickleValue& root = pickle.root();

    PthCheckpoint out;
    if (root.kind != PickleKind::kDict) {
      Fail(path_, ": the checkpoint is a ", PickleKindName(root.kind), ", not a dict (",
           PickleDebugString(root, 2), ")");
    }
    out.model_string = ModelString(root);
    const PickleValue* state_dict = FindStateDict(root);
    for (const auto& [key, value] : state_dict->entries) {
      if (key == nullptr || key->kind != PickleKind::kString || !IsTensorNode(value)) continue;
      out.state_dict[key->text] = BuildTensor(*value, key->text, 0);
    }
    return out;
  }

 private:
  // Runs a reader call, turning LibTorch's multi-line c10::Error into a one-line Error.
  template <typename F>
  auto Call(F&& f) -> decltype(f()) {
    try {
      return f();
    } catch (const c10::Error& e) {
      Fail(path_, ": ", FirstLine(e.what_without_backtrace()));
    }
  }

  void Open() {
    std::error_code ec;
    if (!std::filesystem::is_regular_file(path_, ec)) Fail(path_, ": no such file");
    char magic[4] = {0, 0, 0, 0};
    {
      std::ifstream in(path_, std::ios::binary);
      if (!in) Fail(path_, ": cannot open");
      in.read(magic, 4);
    }
    if (magic[0] != 'P' || magic[1] != 'K') {
      if (static_cast<unsigned char>(magic[0]) == 0x80) {
        Fail(path_,
             ": legacy (pre-1.6, non-zip) torch.save format is not supported; re-save it with "
             "a recent torch.save");
      }
      Fail(path_, ": not a zip archive (torch.save >= 1.6 format expected)");
    }
    try {
      reader_ = std::make_unique<caffe2::serialize::PyTorchStreamReader>(path_);
    } catch (const c10::Error& e) {
      Fail(path_, ": not a readable torch.save archive: ", FirstLine(e.what_without_backtrace()));
    }
  }

  std::string ReadRecordText(const std::string& name) {
    auto [ptr, size] = Call([&] { return reader_->getRecord(name); });
    std::string text(static_cast<const char*>(ptr.get()), size);
    while (!text.empty() && (text.back() == '\n' || text.back() == '\r')) text.pop_back();
    return text;
  }

  std::string ModelString(const PickleValue& root) const {
    const PickleValue* args = root.Lookup("args");
    if (args == nullptr) return "";
    const PickleValue* fields = args;
    if (args->kind == PickleKind::kObject) fields = args->state;  // argparse.Namespace: BUILD dict
    if (fields == nullptr || fields->kind != PickleKind::kDict) return "";
    const PickleValue* model = fields->Lookup("model");
    if (model == nullptr || model->kind != PickleKind::kString) return "";
    return model->text;
  }

  const PickleValue* FindStateDict(const PickleValue& root) const {
    for (const char* key : {"model", "state_dict"}) {
      const PickleValue* v = root.Lookup(key);
      if (v == nullptr) continue;
      if (v->kind != PickleKind::kDict) {
        Fail(path_, ": '", key, "' is a ", PickleKindName(v->kind), " (", PickleDebugString(*v, 1),
             "), not a state dict");
      }
      return v;
    }
    for (const auto& entry : root.entries) {
      if (IsTensorNode(entry.second)) return &root;  // the top level is the state dict
    }
    Fail(path_, ": no 'model' state dict in the checkpoint (keys: ", PickleDebugString(root, 1),
         ")");
  }

  [[noreturn]] void TensorError(const std::string& name, const std::string& what) const {
    Fail(path_, ": tensor '", EscapeForMessage(name), "': ", what);
  }

  static std::vector<int64_t> IntTuple(const PickleValue* v, bool* ok) {
    std::vector<int64_t> out;
    *ok = v != nullptr && (v->kind == PickleKind::kTuple || v->kind == PickleKind::kList);
    if (!*ok) return out;
    for (const PickleValue* item : v->items) {
      if (item == nullptr || item->kind != PickleKind::kInt) {
        *ok = false;
        return out;
      }
      out.push_back(item->integer);
    }
    return out;
  }

  at::Tensor BuildTensor(const PickleValue& v, const std::string& name, int depth) {
    const std::string& fn = v.callable->name;
    const PickleValue* a = v.args;
    if (a == nullptr || a->kind != PickleKind::kTuple)
      TensorError(name, fn + " without an argument tuple");
    const auto& args = a->items;
    if (fn == "_rebuild_parameter" || fn == "_rebuild_parameter_with_state") {
      if (args.empty() || !IsTensorNode(args[0]) || depth > 2) {
        TensorError(name, "unexpected arguments of " + fn);
      }
      return BuildTensor(*args[0], name, depth + 1);
    }
    if (fn != "_rebuild_tensor_v2" && fn != "_rebuild_tensor") {
      TensorError(name, "unsupported tensor kind torch._utils." + EscapeForMessage(fn) +
                            " (only dense tensors are supported)");
    }
    if (args.size() < 4)
      TensorError(name, fn + " with " + std::to_string(args.size()) + " arguments");
    if (args[0] == nullptr || args[0]->kind != PickleKind::kPersistentId) {
      TensorError(name, "its storage is not a persistent id");
    }
    if (args[1] == nullptr || args[1]->kind != PickleKind::kInt || args[1]->integer < 0) {
      TensorError(name, "invalid storage offset");
    }
    const int64_t offset = args[1]->integer;
    bool ok_size = false;
    bool ok_stride = false;
    const std::vector<int64_t> sizes = IntTuple(args[2], &ok_size);
    const std::vector<int64_t> strides = IntTuple(args[3], &ok_stride);
    if (!ok_size || !ok_stride || sizes.size() != strides.size()) {
      TensorError(name, "invalid size/stride tuples");
    }
    const at::Tensor& storage = Storage(*args[0]->args, name);
    const int64_t storage_numel = storage.numel();

    // Bounds: the last element addressed must lie inside the storage.
    bool empty = false;
    for (size_t d = 0; d < sizes.size(); ++d) {
      if (sizes[d] < 0 || strides[d] < 0) TensorError(name, "negative size or stride");
      if (sizes[d] == 0) empty = true;
    }
    if (!empty) {
      int64_t last = offset;
      for (size_t d = 0; d < sizes.size(); ++d) {
        int64_t step = 0;
        if (__builtin_mul_overflow(sizes[d] - 1, strides[d], &step) ||
            __builtin_add_overflow(last, step, &last)) {
          TensorError(name, "size/stride overflow");
        }
      }
      if (last >= storage_numel) {
        TensorError(name, "out of bounds of its storage (offset " + std::to_string(offset) +
                              ", last element " + std::to_string(last) + ", storage has " +
                              std::to_string(storage_numel) + " elements)");
      }
    } else if (offset > storage_numel) {
      TensorError(name, "storage offset past the end of its storage");
    }
    return storage.as_strided(sizes, strides, offset);
  }

  // The flat tensor of one storage record, created once per key and shared.
  const at::Tensor& Storage(const PickleValue& pid, const std::string& name) {
    const auto& f = pid.items;
    if (pid.kind != PickleKind::kTuple || f.size() < 5 || f[0]->kind != PickleKind::kString ||
        f[0]->text != "storage" || f[2]->kind != PickleKind::kString ||
        f[4]->kind != PickleKind::kInt || f[4]->integer < 0) {
      TensorError(name, "unexpected storage id " + PickleDebugString(pid, 2));
    }
    const std::optional<at::ScalarType> dtype = StorageDtype(*f[1]);
    if (!dtype) TensorError(name, "unsupported storage type " + PickleDebugString(*f[1], 1));
    const std::string& key = f[2]->text;
    const int64_t numel = f[4]->integer;
    auto it = storages_.find(key);
    if (it != storages_.end()) {
      if (it->second.scalar_type() != *dtype || it->second.numel() != numel) {
        TensorError(name,
                    "storage '" + EscapeForMessage(key) + "' is used with two types or sizes");
      }
      return it->second;
    }
    const std::string record = "data/" + key;
    if (!Call([&] { return reader_->hasRecord(record); })) {
      TensorError(name, "missing storage record '" + EscapeForMessage(record) + "'");
    }
    const size_t element = c10::elementSize(*dtype);
    uint64_t bytes = 0;
    if (__builtin_mul_overflow(static_cast<uint64_t>(numel), static_cast<uint64_t>(element),
                               &bytes)) {
      TensorError(name, "storage size overflow");
    }
    auto [ptr, size] = Call([&] { return reader_->getRecord(record); });
    if (size < bytes) {
      TensorError(name, "storage record '" + EscapeForMessage(record) + "' has " +
                            std::to_string(size) + " bytes, " + std::to_string(bytes) +
                            " expected");
    }
    at::Tensor flat;
    const auto options = at::TensorOptions().dtype(*dtype);
    if (numel == 0) {
      flat = at::empty({0}, options);
    } else {
      auto holder = std::make_shared<at::DataPtr>(std::move(ptr));
      void* data = holder->get();
      flat = torch::from_blob(
          data, {numel}, [holder](void*) {}, options);
    }
    return storages_.emplace(key, flat).first->second;
  }

  std::string path_;
  std::unique_ptr<caffe2::serialize::PyTorchStreamReader> reader_;
  std::map<std::string, at::Tensor> storages_;
};

}  // namespace

PthCheckpoint LoadPth(const std::string& path) { return PthLoader(path).Load(); }

}  // namespace test3r::io
