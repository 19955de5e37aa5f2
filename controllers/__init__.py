"""Assistive controller plugins (a)-(d) and the (risk-sensitive) Riccati recursion.

Nothing here imports pymunk, pygame or rerun.
"""

from controllers.base import Controller, NoAssist
from controllers.registry import available, canonical, get

__all__ = ["Controller", "NoAssist", "available", "canonical", "get"]
