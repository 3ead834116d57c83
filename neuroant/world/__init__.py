"""3D triangle worlds: the :class:`World` container, loaders and the procedural default world.

:func:`load_world` is the one way from a world's name (``'default'``, ``'empty'``, a path) to a
:class:`World`; :func:`resolve_world_name` the one rule between a command line and a config.
"""

from neuroant.world.load import load_world, resolve_world_name
from neuroant.world.procedural import default_world
from neuroant.world.world import World, WorldError, WorldStats

__all__ = ["World", "WorldError", "WorldStats", "default_world", "load_world", "resolve_world_name"]
