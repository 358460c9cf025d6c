"""One-2-3-45 (Liu et al., NeurIPS 2023): its camera conventions, the official elevation estimator,
and the ``one2345-oracle`` stand-in (GT views, stand-in matchers, visual hull), declared in ``spec``.
Names load lazily (listing methods reads ``spec`` only); the modules import numpy and svrbench,
rasteriser, scikit-image and trimesh load inside the functions."""

from svrbench.bench.core._lazy import lazy_exports

__all__ = ["NEARBY_DELTAS", "ElevationEstimate", "estimate_elevation", "reprojection_error", "triangulate",
           "FOV_DEG", "RADIUS", "SIZE", "relative_camera", "source_deltas", "stage1_deltas"]
_WHERE = {**dict.fromkeys(__all__[:5], "elevation"), **dict.fromkeys(__all__[5:], "poses")}
__getattr__, __dir__ = lazy_exports(__name__, {n: "svrbench.methods.one2345." + m for n, m in _WHERE.items()})
