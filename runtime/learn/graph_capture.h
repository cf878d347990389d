#pragma once
// The warm-up-then-capture step shared by the captured update and policy
// (learn/graphed_update.h, learn/graphed_policy.h). CUDA builds only.
#include <ATen/cuda/CUDAEvent.h>
#include <ATen/cuda/CUDAGraph.h>
#include <c10/cuda/CUDAGuard.h>
#include <c10/cuda/CUDAStream.h>
#include <torch/types.h>

namespace hexnav::learn {

// A graph's capture on its own side stream (CUDA graphs' rule), after
// `warmups_left` eager runs there.
struct GraphCapture {
  GraphCapture(torch::Device device, int warmups)
      : device(device), warmups_left(warmups), stream(c10::cuda::getStreamFromPool(false, device.index())) {}

  // f() on the side stream, ordered after the caller's stream's work, which
  // in turn waits for it: eagerly while warm-ups remain, then once under
  // capture (replayed at once: the capture itself runs nothing). Returns
  // f's result; the capture's is the graph's static outputs.
  template <class F>
  auto run(F&& f) -> decltype(f()) {
    c10::cuda::CUDAStream caller = c10::cuda::getCurrentCUDAStream(device.index());
    at::cuda::CUDAEvent inputs_ready, done;
    inputs_ready.record(caller);
    inputs_ready.block(stream);
    decltype(f()) out;
    {
      c10::cuda::CUDAStreamGuard guard(stream);
      if (warmups_left > 0) {
        --warmups_left;
        out = f();
      } else {
        graph.capture_begin();
        out = f();
        graph.capture_end();
        captured = true;
        graph.replay();
      }
    }
    done.record(stream);
    done.block(caller);
    return out;
  }

  torch::Device device;
  int warmups_left;
  c10::cuda::CUDAStream stream;
  at::cuda::CUDAGraph graph;
  bool captured = false;
};

}  // namespace hexnav::learn
