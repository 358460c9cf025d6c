"""``precomputed`` declared as data (read by the registry without importing :mod:`.precomputed`)."""

from svrbench.methods.base import MethodSpec

SPEC = MethodSpec(
    id="precomputed", target="svrbench.methods.precomputed:PrecomputedMethod", kind="adapter",
    description="reads <root>/<item_id>.{glb,obj,ply} made elsewhere",
    version="precomputed", resources={"gpu": 0},
    options={"root": "folder of the meshes (required)", "frame": "frame of those files",
             "version": "a label for the results", "pattern": "path under root with {id}, e.g. {id}/mesh.ply"})
SPECS = (SPEC,)
