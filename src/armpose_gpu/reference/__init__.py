"""Pure-NumPy reference of every WGSL kernel: the test oracle and the CPU baseline."""
