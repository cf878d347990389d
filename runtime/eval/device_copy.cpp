#include "eval/device_copy.h"

#include <cstring>
#include <string>

#include "core/error.h"

#if defined(HEXNAV_WITH_CUDA)
#include <cuda_runtime_api.h>
#endif

namespace hexnav::eval {
namespace {

#if defined(HEXNAV_WITH_CUDA)
void check(cudaError_t e, const char* what) {
  if (e != cudaSuccess) throw Error(std::string("evaluation: ") + what + ": " + cudaGetErrorString(e));
}
#else
[[noreturn]] void no_cuda(const char* what) {
  throw Error(std::string("evaluation: ") + what + ": a CUDA buffer, but hexnav was built without CUDA");
}
#endif

}  // namespace

void copy_to_host(void* dst, const BufferView& src) {
  if (src.device == DeviceKind::cpu) {
    std::memcpy(dst, src.data, size_t(src.bytes()));
    return;
  }
#if defined(HEXNAV_WITH_CUDA)
  check(cudaMemcpy(dst, src.data, size_t(src.bytes()), cudaMemcpyDeviceToHost), "reading back a buffer");
#else
  no_cuda("reading back a buffer");
#endif
}

DeviceFloats::DeviceFloats(size_t n, DeviceKind device) : m_n(n), m_device(device) {
  if (device == DeviceKind::cpu) {
    m_host.resize(n);
    m_data = m_host.data();
    return;
  }
#if defined(HEXNAV_WITH_CUDA)
  check(cudaMalloc(reinterpret_cast<void**>(&m_data), n * sizeof(float)), "allocating the action buffer");
#else
  no_cuda("allocating the action buffer");
#endif
}

DeviceFloats::~DeviceFloats() {
#if defined(HEXNAV_WITH_CUDA)
  if (m_device == DeviceKind::cuda && m_data) cudaFree(m_data);
#endif
}

void DeviceFloats::upload(const float* host) {
  if (m_device == DeviceKind::cpu) {
    std::memcpy(m_data, host, m_n * sizeof(float));
    return;
  }
#if defined(HEXNAV_WITH_CUDA)
  check(cudaMemcpy(m_data, host, m_n * sizeof(float), cudaMemcpyHostToDevice), "writing the actions");
#else
  no_cuda("writing the actions");
#endif
}

}  // namespace hexnav::eval
