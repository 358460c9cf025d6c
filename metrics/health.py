"""Mesh health of one prediction, independent of the GT: is it usable as delivered?

From arrays as the file stores them (all scene parts concatenated, nothing cleaned), with trimesh,
pymeshlab and manifold3d doing the geometry:

- ``triangles``, ``vertices``: the file's counts (a UV or normal seam splits vertices, so a textured mesh
  counts more vertices than positions).
- topology is taken after welding vertices at equal positions (``trimesh.Trimesh.merge_vertices``), as a
  modelling tool's "merge by distance 0" would: ``watertight`` 100 when every edge is shared by exactly two
  faces (``trimesh.Trimesh.is_watertight``), else 0; ``non_manifold_edges``: undirected edges
  (``trimesh.Trimesh.edges_sorted``) in more than two faces, ``edge_manifold`` 100 when there is none;
  ``components`` (faces joined through shared edges, ``trimesh.graph.connected_component_labels``) and
  ``floater_share``: the percent of the surface area outside the largest component;
  ``self_intersections``: faces that intersect a non-adjacent face (pymeshlab
  ``compute_selection_by_self_intersections_per_face``); ``degenerate_faces``: zero-area faces
  (``trimesh.Trimesh.nondegenerate_faces``, height 1e-8 of the bounding-box diagonal).
- ``manifold3d``: the status manifold3d gives the welded mesh (``"NoError"`` = a closed oriented
  2-manifold it accepts for booleans), a note rather than a column.
- ``has_uv``, ``has_texture`` (100 / 0) and ``file_mb`` (10^6 bytes) come from the caller (the file).

Flags are 100 / 0 so that a table's mean is the percent of predictions with the property.
"""

from __future__ import annotations

import numpy as np

DEGENERATE_HEIGHT = 1e-8  # of the bounding-box diagonal


def mesh_health(vertices: np.ndarray, faces: np.ndarray, *, has_uv: bool | None = None,
                has_texture: bool | None = None, file_bytes: int | None = None,
                self_intersections: bool = True) -> dict:
    """Health values of a triangle mesh (``vertices`` (V,3), ``faces`` (F,3) as stored); see the module
    docstring. Values not given (``has_uv`` ...) are None. ``self_intersections=False`` skips that test
    (None)."""
    import pymeshlab
    import trimesh
    from trimesh.graph import connected_component_labels

    v = np.asarray(vertices, np.float64).reshape(-1, 3)
    f = np.asarray(faces, np.int64).reshape(-1, 3)
    out = {"triangles": int(len(f)), "vertices": int(len(v))}
    m = trimesh.Trimesh(v, f, process=False, validate=False)
    m.merge_vertices(merge_tex=True, merge_norm=True)
    diag = float(np.linalg.norm(np.ptp(m.vertices, axis=0))) if len(m.vertices) else 0.0
    nondeg = m.nondegenerate_faces(height=DEGENERATE_HEIGHT * max(diag, 1e-300))
    out["degenerate_faces"] = int((~nondeg).sum())
    out["watertight"] = 100.0 if m.is_watertight else 0.0
    _, per_edge = np.unique(m.edges_sorted, axis=0, return_counts=True)  # faces on each undirected edge
    out["non_manifold_edges"] = int((per_edge > 2).sum())
    out["edge_manifold"] = 100.0 if out["non_manifold_edges"] == 0 else 0.0
    labels = connected_component_labels(m.face_adjacency, node_count=len(m.faces))
    area = np.bincount(labels, weights=m.area_faces, minlength=int(labels.max()) + 1 if len(labels) else 0)
    out["components"] = int(len(area))
    total = float(area.sum())
    out["floater_share"] = 100.0 * (1.0 - float(area.max()) / total) if total > 0 else None
    if self_intersections:
        ms = pymeshlab.MeshSet()
        ms.add_mesh(pymeshlab.Mesh(vertex_matrix=np.asarray(m.vertices, np.float64),
                                   face_matrix=np.asarray(m.faces, np.int32)))
        ms.compute_selection_by_self_intersections_per_face()
        out["self_intersections"] = int(ms.current_mesh().selected_face_number())
    else:
        out["self_intersections"] = None
    out["has_uv"] = None if has_uv is None else (100.0 if has_uv else 0.0)
    out["has_texture"] = None if has_texture is None else (100.0 if has_texture else 0.0)
    out["file_mb"] = None if file_bytes is None else float(file_bytes) / 1e6
    return out


def manifold_status(vertices: np.ndarray, faces: np.ndarray) -> str:
    """manifold3d's status for the mesh welded at equal positions (``"NoError"``: a closed oriented
    2-manifold)."""
    import manifold3d
    import trimesh

    m = trimesh.Trimesh(np.asarray(vertices, np.float64), np.asarray(faces, np.int64), process=False, validate=False)
    m.merge_vertices(merge_tex=True, merge_norm=True)
    mesh = manifold3d.Mesh(vert_properties=np.asarray(m.vertices, np.float32), tri_verts=np.asarray(m.faces, np.uint32))
    return str(manifold3d.Manifold(mesh).status()).rsplit(".", 1)[-1]
