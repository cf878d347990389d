# Benchmarks are added with the environments they measure.
