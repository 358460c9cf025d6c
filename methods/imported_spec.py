"""``imported`` declared as data (read by the registry without importing :mod:`.imported`)."""

from svrbench.methods.base import MethodSpec

SPEC = MethodSpec(
    id="imported", target="svrbench.methods.imported:ImportedMethod", kind="adapter",
    description="outputs of a preset's method made elsewhere (svrbench import), with the preset's frame",
    version="imported", needs=("camera",), resources={"gpu": 0},
    options={"index": "the index.json written by svrbench import (required)"})
SPECS = (SPEC,)
