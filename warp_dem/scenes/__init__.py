"""Built-in scenes: the demo drop and the pour benchmark."""

from .drop import drop_scene

__all__ = ["drop_scene"]
