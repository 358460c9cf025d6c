"""``ellipsoid`` declared as data (read by the registry without importing :mod:`.ellipsoid`)."""

from svrbench.methods.base import MethodSpec

SPEC = MethodSpec(
    id="ellipsoid", target="svrbench.methods.ellipsoid:EllipsoidMethod", kind="baseline",
    description="ellipsoid fitted to the reference silhouette and camera (MeTTA's no-initial-mesh ablation)",
    needs=("mask", "camera"), resources={"gpu": 0, "ram_gb": 0.1},
    options={"subdivisions": "icosphere level 1..6 (3: 642 vertices)"})
SPECS = (SPEC,)
