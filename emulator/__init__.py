"""The physical world: base station, optics, photodiode front ends, down to comparator edges."""
from .edges import Edge

__all__ = ["Edge"]
