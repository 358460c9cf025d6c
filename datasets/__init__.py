"""Dataset loaders, mesh I/O and frame conversion (importing this package imports nothing heavy)."""

from .errors import InputError
from .frames import FRAME_NAMES, frame_matrix, is_reflection, to_canonical
from .item import Item, View
from .meshio import MESH_SUFFIXES, LoadedMesh, load_mesh, mesh_from_arrays, triangle_areas
from .registry import DATASETS, Dataset, load_dataset

__all__ = ["InputError", "FRAME_NAMES", "frame_matrix", "is_reflection", "to_canonical", "Item", "View",
           "MESH_SUFFIXES", "LoadedMesh", "load_mesh", "mesh_from_arrays", "triangle_areas", "DATASETS", "Dataset",
           "load_dataset"]
