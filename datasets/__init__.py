"""Dataset loaders, mesh I/O and frame conversion (importing this package imports nothing heavy)."""

from .errors import InputError
from .frames import FRAME_NAMES, frame_matrix, is_reflection, to_canonical
from .meshio import MESH_SUFFIXES, LoadedMesh, load_mesh, mesh_from_arrays, triangle_areas

__all__ = ["InputError", "FRAME_NAMES", "frame_matrix", "is_reflection", "to_canonical", "MESH_SUFFIXES",
           "LoadedMesh", "load_mesh", "mesh_from_arrays", "triangle_areas"]
