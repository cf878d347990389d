# CUDA kernels.
