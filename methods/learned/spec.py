"""``onnx``, ``occnet-procedural-ours``, ``pifu-procedural-ours`` and ``depthhull-procedural-ours`` declared as data (read by the registry without importing
onnxruntime or :mod:`.onnx_method`)."""

from svrbench.methods.base import MethodSpec

_COMMON = dict(needs=("mask", "camera"), resources={"gpu": 0, "ram_gb": 0.5})
_SHIPPED_OPTIONS = {"spec": "another ONNX spec TOML (default: the shipped weights/)",
                    "fill": "force the fill rule at this fill"}

SPECS = (
    MethodSpec(id="occnet-procedural-ours", target="svrbench.methods.learned.onnx_method:ProceduralOccNet",
               kind="ours", description="ours, not a paper's model: CNN -> 32^3 occupancy trained on procedural "
                                        "shapes (ONNX)",
               options=_SHIPPED_OPTIONS, **_COMMON),
    MethodSpec(id="pifu-procedural-ours", target="svrbench.methods.learned.onnx_method:PixelAlignedProcedural",
               kind="ours", description="ours, not a paper's model: pixel-aligned implicit occupancy (PIFu-style "
                                        "image features at projected 3D points, 64^3 queries) trained on procedural "
                                        "shapes (ONNX)",
               options=_SHIPPED_OPTIONS, **_COMMON),
    MethodSpec(id="depthhull-procedural-ours", target="svrbench.methods.learned.onnx_method:TwoDepthProcedural",
               kind="ours", description="ours, not a paper's model: the silhouette cone cut along each pixel's ray "
                                        "to a near and a far depth predicted by a U-Net trained on procedural shapes "
                                        "(ONNX)",
               options=_SHIPPED_OPTIONS, **_COMMON),
    MethodSpec(id="onnx", target="svrbench.methods.learned.onnx_method:OnnxMethod", kind="adapter",
               description="any ONNX image-to-3D model declared by a TOML spec (crop, normalisation, grid/points "
                           "output)",
               options={"spec": "the ONNX spec: a TOML path or a table (required)",
                        "base_dir": "folder relative paths of a table spec start from",
                        "fill": "force the fill rule at this fill"}, **_COMMON),
)
