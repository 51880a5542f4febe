"""What a user runs: the armpose-gpu command line, the live server, capture
from cameras and videos, recordings and exports, smoothing and the overlay.

Nothing here is imported by the library's stages; import the module you need
(``armpose_gpu.app.cli``, ``armpose_gpu.app.serve``, ...)."""
