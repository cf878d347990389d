#pragma once
// Host <-> backend buffer copies for the evaluation loop, which reads a few
// state buffers back after every step and writes the reference policies'
// actions: plain memcpy on the CPU backend, cudaMemcpy on the CUDA one
// (compiled where HEXNAV_CUDA is on; elsewhere a CUDA buffer is an error).
// Plain C++: no CUDA headers here.
#include <cstddef>
#include <cstdint>
#include <vector>

#include "core/buffers.h"

namespace hexnav::eval {

// Copies `src` (all of it) into `dst` on the host; `dst` holds src.bytes().
// The caller has synchronised the backend that writes `src`.
void copy_to_host(void* dst, const BufferView& src);

// Typed host copy of a whole buffer.
template <class T>
std::vector<T> host_copy(const BufferView& src) {
  std::vector<T> out(size_t(src.bytes()) / sizeof(T));
  copy_to_host(out.data(), src);
  return out;
}

// A [n] float32 buffer on a backend's device (host memory for the CPU),
// written from the host.
class DeviceFloats {
 public:
  DeviceFloats(size_t n, DeviceKind device);
  ~DeviceFloats();
  DeviceFloats(const DeviceFloats&) = delete;
  DeviceFloats& operator=(const DeviceFloats&) = delete;

  // Copies n floats from the host and waits for the copy.
  void upload(const float* host);
  float* data() { return m_data; }

 private:
  size_t m_n;
  DeviceKind m_device;
  float* m_data = nullptr;
  std::vector<float> m_host;  // the storage on the CPU
};

}  // namespace hexnav::eval
