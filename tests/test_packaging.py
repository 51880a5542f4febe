"""The wheel ships every subpackage: pyproject.toml lists them by hand, and a missing one installs a
package that cannot be imported (``pip install .`` is what a user and tools/dev.sh run)."""

import pathlib

import pytest

tomllib = pytest.importorskip("tomllib")  # Python 3.11 and newer

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_every_subpackage_is_in_the_wheel():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(config["packages"])
    src = ROOT / "src"
    found = {".".join(p.parent.relative_to(src).parts) for p in src.rglob("__init__.py")}
    found = {name for name in found if "__pycache__" not in name}
    missing = sorted(found - listed)
    assert not missing, f"add {missing} to [tool.setuptools] packages in pyproject.toml"
    assert "armpose_gpu.shaders" in listed and config["package-dir"]["armpose_gpu.shaders"] == "shaders"
