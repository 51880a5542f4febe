"""The sub-commands of ``armpose-gpu``, a module per thing the user does: each holds its commands' option
builders (``add_*``) beside their handlers (``cmd_*``); :mod:`armpose_gpu.app.cli` lists them and runs one.

- :mod:`.run`: ``run`` (poses from a video) and ``demo`` (the same on a rendered video, with its accuracy)
- :mod:`.library`: ``poses`` and ``build-library`` (made ahead of a run)
- :mod:`.calibrate`: ``calibration-target``, ``calibrate`` and ``cameras`` (several cameras in one world frame)
- :mod:`.serve`: ``serve`` (the live server)
- :mod:`.adapter`: ``info`` and ``bench`` (the wgpu adapter, and how fast it runs the kernels)
- :mod:`.common`: what they share (the user error, the parser, argument types, output checks)
"""
