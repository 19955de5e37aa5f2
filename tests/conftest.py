"""Shared test set-up.

The layout mirrors the packages (tests/app/, tests/controllers/, tests/models/, tests/trials/...).
There is no ``__init__.py`` anywhere under tests/: pytest's default ``prepend`` import mode puts
this folder on ``sys.path`` (it holds the rootdir conftest), so helper modules such as
``reference_builders`` import by their plain name from any sub-folder.  Test files therefore need
unique basenames; pytest says so loudly if two collide.
"""

from __future__ import annotations

import os

# Headless pygame and matplotlib for every test (the window tests draw into real surfaces).
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
os.environ.setdefault("MPLBACKEND", "Agg")
