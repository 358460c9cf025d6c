"""The shipped learned models (``methods/learned/weights``): each ONNX file is the one its training record names
(size, sha256, and the adapter spec that pins the hash), within the 20 MB budget, and its record is whole."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest

WEIGHTS = Path(__file__).resolve().parents[2] / "methods" / "learned" / "weights"
SHIPPED = {  # id -> (the loss-curve key its trainer writes, the make target that trains it)
    "occnet-procedural-ours": ("loss", "train-base"),
    "pifu-procedural-ours": ("bce", "train-pifu"),
    "depthhull-procedural-ours": ("l1", "train-depth"),
}


@pytest.mark.parametrize("model_id", sorted(SHIPPED))
def test_shipped_onnx_hash_size_and_record(model_id):
    key, target = SHIPPED[model_id]
    path = WEIGHTS / f"{model_id}.json"
    if not path.exists():
        pytest.skip(f"{path} is not shipped (run `make {target}`)")
    rec = json.loads(path.read_text())
    onnx_path = WEIGHTS / rec["onnx"]["file"]
    assert onnx_path.stat().st_size == rec["onnx"]["bytes"] <= 20 * 2 ** 20
    assert hashlib.sha256(onnx_path.read_bytes()).hexdigest() == rec["onnx"]["sha256"]
    assert rec["onnx"]["sha256"] in (WEIGHTS / f"{model_id}.toml").read_text()
    assert rec["data_hash"] and rec["code_version"] and len(rec["loss_curve"]) == rec["config"]["epochs"]
    assert rec["loss_curve"][-1][key] < rec["loss_curve"][0][key]
    assert rec["onnx_vs_torch_max_abs_diff"] <= 1e-4
