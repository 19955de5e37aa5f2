"""mkdocs hook: let mkdocstrings (griffe) find the ``assistlab`` namespace.

The four top-level folders app/, controllers/, models/, trials/ are installed as
``assistlab.app`` ... ``assistlab.trials`` through setuptools ``package-dir``
(pyproject.toml); there is no ``assistlab/`` folder.  griffe finds packages
statically on ``sys.path``-like search paths and cannot follow that mapping (nor
the editable install's path hook), so this hook builds a folder of symlinks,
``<tmp>/assistlab-docs-ns/assistlab/<name> -> <repo>/<folder>``, from the
``package-dir`` table itself and puts it first on the python handler's ``paths``.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import tomllib
from pathlib import Path

from mkdocs.plugins import event_priority


def _namespace_root(repo: Path) -> Path:
    with open(repo / "pyproject.toml", "rb") as f:
        package_dir = tomllib.load(f)["tool"]["setuptools"]["package-dir"]
    digest = hashlib.sha256(str(repo).encode()).hexdigest()[:12]
    root = Path(tempfile.gettempdir()) / f"assistlab-docs-ns-{digest}"
    for name, folder in package_dir.items():
        parts = name.split(".")
        link = root.joinpath(*parts)
        link.parent.mkdir(parents=True, exist_ok=True)
        target = (repo / folder).resolve()
        if link.is_symlink() and Path(os.readlink(link)) == target:
            continue
        if link.is_symlink() or link.exists():
            link.unlink()
        link.symlink_to(target, target_is_directory=True)
    return root


@event_priority(100)  # before mkdocstrings reads its handler options
def on_config(config):
    repo = Path(config.config_file_path).resolve().parent
    root = str(_namespace_root(repo))
    python = config.plugins["mkdocstrings"].config.handlers.setdefault("python", {})
    paths = list(python.get("paths", []))
    if root not in paths:
        python["paths"] = [root, *paths]
    return config
