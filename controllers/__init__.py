"""Assistive controller plugins (a)-(d) and the (risk-sensitive) Riccati recursion.

Nothing here imports pymunk, pygame or rerun.  Importing the package registers
the built-in plugins (``controllers.plugins`` calls ``registry.register``; the
registry itself imports no plugin, so there is no import cycle).
"""

from controllers.base import Controller, NoAssist
from controllers.registry import available, canonical, get
from controllers import plugins as _plugins  # noqa: F401  (registers lqr, risk-neutral, risk-averse, risk-seeking)
from controllers.plugins import DEFAULT_BETA, PAPER_SET, RiccatiController, admissible_theta, plan_paper_set
from controllers.riccati import RiccatiBreakdown

__all__ = ["Controller", "NoAssist", "RiccatiController", "RiccatiBreakdown", "DEFAULT_BETA", "PAPER_SET", "plan_paper_set",
           "admissible_theta", "available", "canonical", "get"]
