"""``oracle`` declared as data (read by the registry without importing :mod:`.oracle`)."""

from svrbench.methods.base import MethodSpec

SPEC = MethodSpec(
    id="oracle", target="svrbench.methods.oracle:OracleMethod", kind="validation",
    description="the GT mesh, optionally transformed / noised / decimated (validates alignment and metrics)",
    needs=("gt_mesh",), resources={"gpu": 0, "ram_gb": 1},
    options={"scale": "uniform scale of the similarity applied to the GT",
             "yaw_deg": "rotation about +Y (degrees)",
             "translation": "[x, y, z] added last (world units)",
             "mirror": "reflect x -> -x first (winding flipped)",
             "sigma": "std of the vertex noise along normals (world units)",
             "decimate": "target face fraction in (0, 1]",
             "seed": "noise seed (default: the run seed)"})
SPECS = (SPEC,)
