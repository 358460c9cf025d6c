"""``one2345-oracle`` declared as data (read by the registry without importing :mod:`.method`)."""

from svrbench.methods.base import MethodSpec

SPEC = MethodSpec(
    id="one2345-oracle", target="svrbench.methods.one2345.method:One2345OracleMethod", kind="published",
    stand_in=True, needs=("camera", "gt_mesh"), resources={"gpu": 0, "ram_gb": 1}, placement="gt",
    description="One-2-3-45's poses and elevation estimator on GT views, visual-hull reconstruction (stand-in)",
    options={"matcher": "keypoint tracks: oracle | orb | sift",
             "elevation": "'estimate' (the official estimator) or degrees",
             "resolution": "visual-hull voxels along the longest side", "norm": "reprojection error norm"})
SPECS = (SPEC,)
