"""The physical world: base station, optics, photodiode front ends, down to comparator edges."""
from .config import ConfigError, WorldConfig
from .edges import Edge
from .world import Crossing, World

__all__ = ["ConfigError", "Crossing", "Edge", "World", "WorldConfig"]
