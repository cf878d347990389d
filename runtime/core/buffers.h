#pragma once
// Buffers a backend owns and hands out without copying: to the Python module
// (DLPack, buffer protocol) and to LibTorch (torch::from_blob), and the
// layout descriptions they are made from. Plain C++.
#include <cstdint>
#include <initializer_list>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "core/error.h"
#include "core/vec2.h"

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

// The DType of a buffer's element type, and how many values of it one
// element holds (a Vec2 is two float32 values: an extra trailing dimension 2).
template <class T>
struct BufferElement;
template <>
struct BufferElement<float> {
  static constexpr DType dtype = DType::float32;
  static constexpr int64_t lanes = 1;
};
template <>
struct BufferElement<uint8_t> {
  static constexpr DType dtype = DType::uint8;
  static constexpr int64_t lanes = 1;
};
template <>
struct BufferElement<int32_t> {
  static constexpr DType dtype = DType::int32;
  static constexpr int64_t lanes = 1;
};
template <>
struct BufferElement<uint32_t> {
  static constexpr DType dtype = DType::uint32;
  static constexpr int64_t lanes = 1;
};
template <>
struct BufferElement<Vec2> {
  static constexpr DType dtype = DType::float32;
  static constexpr int64_t lanes = 2;
};

// The shape of one row of a buffer: at most three dimensions, held inline
// (rows_at runs once per environment and observation: no allocation).
struct RowShape {
  int64_t dims[3] = {0, 0, 0};
  int32_t rank = 0;
  RowShape() = default;
  RowShape(std::initializer_list<int64_t> d) {
    if (d.size() > 3) throw Error("RowShape: " + std::to_string(d.size()) + " dimensions, at most 3");
    for (int64_t v : d) dims[rank++] = v;
  }
  int64_t elements() const {
    int64_t n = 1;
    for (int32_t i = 0; i < rank; ++i) n *= dims[i];
    return n;
  }
};

// Layout descriptions. A struct of typed buffer pointers (EnvArrays,
// HexOutputs, ...) is described once, beside the struct, by an overload of
//
//   template <class F> void describe_buffers(Fields& fields, const Config&... config, F&& f)
//
// that calls f(name, fields.member, row_shape) for every member in buffer
// order, row_shape (a RowShape: {}, {M}, {M, K_cell, 12}, ...) being the
// shape of one row (one environment) in elements of the member's type. The
// buffer list (layout_of), the pointers into given buffers (bind_buffers)
// and the pointers of row e (rows_at) all follow from that description.

// The buffers a description lists for `rows` rows (no data): shape
// [rows, row_shape..., 2 for a Vec2], dtype from the member's type.
template <class Fields, class... Config>
std::vector<BufferView> layout_of(int64_t rows, const Config&... config) {
  std::vector<BufferView> out;
  Fields fields{};
  describe_buffers(fields, config..., [&](const char* name, auto*& member, RowShape row_shape) {
    using Element = BufferElement<std::remove_cv_t<std::remove_reference_t<decltype(*member)>>>;
    std::vector<int64_t> shape{rows};
    shape.insert(shape.end(), row_shape.dims, row_shape.dims + row_shape.rank);
    if (Element::lanes > 1) shape.push_back(Element::lanes);
    out.push_back(make_buffer_view(name, Element::dtype, std::move(shape)));
  });
  return out;
}

// The description's pointers into `buffers`, found by name; throws
// hexnav::Error naming the buffer that is missing or has another dtype.
template <class Fields, class... Config>
Fields bind_buffers(const std::vector<BufferView>& buffers, const Config&... config) {
  Fields fields{};
  describe_buffers(fields, config..., [&](const char* name, auto*& member, RowShape) {
    using T = std::remove_reference_t<decltype(*member)>;
    using Element = BufferElement<std::remove_cv_t<T>>;
    for (const BufferView& b : buffers) {
      if (b.name != name) continue;
      if (b.dtype != Element::dtype) {
        throw Error(std::string("buffer ") + name + " has dtype " + dtype_name(b.dtype) + ", expected " +
                    dtype_name(Element::dtype));
      }
      member = static_cast<T*>(b.data);
      return;
    }
    throw Error(std::string("no buffer named \"") + name + "\" among the " + std::to_string(buffers.size()) +
                " given");
  });
  return fields;
}

// `fields` advanced to row e: every pointer by e rows of its buffer.
template <class Fields, class... Config>
Fields rows_at(Fields fields, int64_t e, const Config&... config) {
  describe_buffers(fields, config..., [&](const char*, auto*& member, RowShape row_shape) {
    member += e * row_shape.elements();  // elements of the member's type (a Vec2 is one)
  });
  return fields;
}

}  // namespace hexnav
