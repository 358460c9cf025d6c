"""``hull1v`` declared as data (read by the registry without importing :mod:`.hull1v`)."""

from svrbench.methods.base import MethodSpec

SPEC = MethodSpec(
    id="hull1v", target="svrbench.methods.hull1v:Hull1VMethod", kind="baseline",
    description="single-view silhouette cone carved by an inflation depth prior (lower-bound baseline)",
    needs=("mask", "camera"), resources={"gpu": 0, "ram_gb": 0.5},
    options={"profile": "depth prior: round (inflation) | slab (constant thickness)",
             "resolution": "voxels along the grid's longest side",
             "smooth": "Gaussian smoothing of the indicator (voxels)"})
SPECS = (SPEC,)
