"""The physical world: base station, optics, photodiode front ends, down to comparator edges."""
from .config import WorldConfig
from .edges import Edge
from .world import Crossing, CrossingTimes, EdgeColumns, World

__all__ = ["Crossing", "CrossingTimes", "Edge", "EdgeColumns", "World", "WorldConfig"]
