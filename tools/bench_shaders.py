#!/usr/bin/env python3
"""The shader benchmark: the same code as `armpose-gpu bench` (see docs/benchmarks.md).

python tools/bench_shaders.py [--quick] [--json out.json] [--compare A.json B.json] [--size 640x480] ...
"""

import sys

from armpose_gpu.app.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", *sys.argv[1:]]))
