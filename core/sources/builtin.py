"""The built-in environment sources, registered through the same hook a third party uses."""

from ..hookspecs import hookimpl
from .boxes import BoxesSource
from .grids import BinvoxSource, NpySource
from .meshes import MeshSource
from .octomap import OctoMapSource
from .pointcloud import PointCloudSource

BUILTIN = (BinvoxSource, NpySource, BoxesSource, MeshSource, PointCloudSource, OctoMapSource)


@hookimpl
def register_sources(register):
    for cls in BUILTIN:
        register(cls)
