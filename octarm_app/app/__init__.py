"""The browser app (viser): scene, controls, readouts and plots around one `SimEngine`."""

from .server import serve

__all__ = ["serve"]
