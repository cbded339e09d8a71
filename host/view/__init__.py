"""Live 3D view of the tracked objects in a browser, served by the host process (issue 7)."""
from host.view.scene import scene_for, scene_stations
from host.view.server import ViewPortInUseError, ViewServer

__all__ = ["ViewServer", "ViewPortInUseError", "scene_for", "scene_stations"]
