"""The task model: demonstrations, a left-to-right HMM and Gaussian mixture regression.

Nothing here imports pymunk, pygame or rerun.  The :class:`Reference` is the one
object that passes from here to ``controllers``.
"""

from models.errors import InputError
from models.reference import Reference

__all__ = ["InputError", "Reference"]
