"""Build hook: ship the top-level ``arm_models/`` and ``static/`` inside the package.

The project is configured in ``pyproject.toml``; this file only adds one step to
setuptools' ``build_py``: copy each folder in ``app.resources.DATA_FOLDERS``
into the built package as ``app/_data/<folder>``, where :mod:`app.resources` looks
first. The top-level folders stay the one source (a lab edits them there); an
editable install copies nothing and reads them in place.
"""

import importlib.util
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

ROOT = Path(__file__).resolve().parent


def _data_folders() -> tuple[str, ...]:
    """``app.resources.DATA_FOLDERS``, read from the source without importing ``app``."""
    spec = importlib.util.spec_from_file_location("_dpcc_resources", ROOT / "app" / "resources.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return tuple(module.DATA_FOLDERS)


class BuildPyWithData(build_py):
    """``build_py`` that also copies the data folders into ``app/_data``."""

    def _data_files_out(self) -> list[tuple[Path, Path]]:
        out = Path(self.build_lib) / "app" / "_data"
        pairs = []
        for folder in _data_folders():
            for src in sorted((ROOT / folder).rglob("*")):
                if src.is_file() and "__pycache__" not in src.parts:
                    pairs.append((src, out / src.relative_to(ROOT)))
        return pairs

    def run(self) -> None:
        super().run()
        if self.editable_mode:  # the checkout's own folders are read in place
            return
        for src, dst in self._data_files_out():
            self.mkpath(str(dst.parent))
            self.copy_file(str(src), str(dst))

    def get_outputs(self, include_bytecode: bool = True) -> list[str]:
        outputs = list(super().get_outputs(include_bytecode))
        if not self.editable_mode:
            outputs += [str(dst) for _, dst in self._data_files_out()]
        return outputs


setup(cmdclass={"build_py": BuildPyWithData})
