"""Measuring the system: the synthetic scene renderer with ground truth, the
error metrics, the depth branches of one view, and ``armpose-gpu bench``.

Import the module you need (``armpose_gpu.eval.scene``, ``armpose_gpu.eval.bench``, ...)."""
