"""Dataset loaders, mesh I/O and frame conversion (importing this package imports nothing heavy)."""

from svrbench.bench.core.errors import InputError
from svrbench.bench.core.frames import FRAME_NAMES, frame_matrix, to_canonical
from svrbench.datasets.base import Item, View
from svrbench.bench.core.meshio import MESH_SUFFIXES, LoadedMesh, load_mesh, mesh_from_arrays, triangle_areas
from svrbench.datasets.registry import DATASETS, Dataset, load_dataset
from svrbench.datasets.spec import DatasetSpec

__all__ = ["InputError", "FRAME_NAMES", "frame_matrix", "to_canonical", "Item", "View",
           "MESH_SUFFIXES", "LoadedMesh", "load_mesh", "mesh_from_arrays", "triangle_areas", "DATASETS", "Dataset",
           "load_dataset", "DatasetSpec"]
