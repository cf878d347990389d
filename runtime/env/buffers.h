#pragma once
// Buffers a backend owns and hands out without copying: to the Python module
// (DLPack, buffer protocol) and to LibTorch (torch::from_blob). Plain C++.
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

namespace hexnav {

enum class DType { float32, uint8, int32, uint32 };
enum class DeviceKind { cpu, cuda };

inline int64_t dtype_size(DType t) { return t == DType::uint8 ? 1 : 4; }
inline const char* dtype_name(DType t) {
  switch (t) {
    case DType::float32: return "float32";
    case DType::uint8: return "uint8";
    case DType::int32: return "int32";
    case DType::uint32: return "uint32";
  }
  return "?";
}

// A view of one contiguous, row-major buffer owned by a backend.
struct BufferView {
  std::string name;            // e.g. "obs/E", "reward", "state/position"
  void* data = nullptr;        // host pointer (cpu) or device pointer (cuda)
  DType dtype = DType::float32;
  std::vector<int64_t> shape;  // row-major
  DeviceKind device = DeviceKind::cpu;
  int32_t device_index = 0;

  int64_t elements() const {
    int64_t n = 1;
    for (int64_t d : shape) n *= d;
    return n;
  }
  int64_t bytes() const { return elements() * dtype_size(dtype); }
};

inline BufferView make_buffer_view(std::string name, DType dtype, std::vector<int64_t> shape, void* data = nullptr,
                                   DeviceKind device = DeviceKind::cpu, int32_t device_index = 0) {
  BufferView v;
  v.name = std::move(name);
  v.data = data;
  v.dtype = dtype;
  v.shape = std::move(shape);
  v.device = device;
  v.device_index = device_index;
  return v;
}

}  // namespace hexnav
