"""Speed and comparison benchmarks (not tests): ``python -m benchmarks [NAME ...]``."""
