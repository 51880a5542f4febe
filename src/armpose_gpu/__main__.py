"""``python -m armpose_gpu``: the same as the ``armpose-gpu`` command."""

import sys

from .app.cli import main

sys.exit(main())
