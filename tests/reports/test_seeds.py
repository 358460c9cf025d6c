"""`seeds = [...]` on a method entry: one entry per seed, the method's context seed, and the seed spread
reported apart from the item spread."""

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh

from svrbench.bench.cli import main
from svrbench.bench.core.errors import InputError
from svrbench.bench.harness.config import parse_methods
from svrbench.reports.run import load_run
from svrbench.reports.seeds import seed_groups, seed_spreads, spread
from svrbench.reports.tables import build_table


def test_entries_per_seed_and_errors():
    ms = parse_methods([{"id": "oracle", "seeds": [0, 2]}, {"id": "hull1v"}], "run.toml")
    assert [m.label for m in ms] == ["oracle@seed0", "oracle@seed2", "hull1v"]
    assert [m.seed for m in ms] == [0, 2, None]
    assert "seed" not in ms[2].fingerprint() and ms[0].fingerprint()["seed"] == 0  # old keys unchanged
    for bad in ([], [1, 1], [-1], ["0"], [True]):
        with pytest.raises(InputError, match=r"methods\[0\].seeds"):
            parse_methods([{"id": "oracle", "seeds": bad}], "run.toml")
    with pytest.raises(InputError, match="taken"):
        parse_methods([{"id": "x", "label": "a@seed1"}, {"id": "y", "label": "a", "seeds": [1, 2]}], "run.toml")
    assert seed_groups(["a@seed0", "a@seed1", "b@seed3", "c"]) == {"a": {0: "a@seed0", 1: "a@seed1"}}


def test_spread_separates_items_from_seeds():
    a = np.array([1.0, 3.0, 8.0, 4.0])  # item effects
    b = np.array([0.0, 0.5, -0.5])  # seed effects
    mean, item_sd, seed_sd_item, seed_sd_mean = spread(a[:, None] + b[None, :])
    assert mean == pytest.approx(a.mean()) and item_sd == pytest.approx(a.std(ddof=1))
    assert seed_sd_item == pytest.approx(b.std(ddof=1)) and seed_sd_mean == pytest.approx(b.std(ddof=1))


def test_run_with_seeds_reports_the_seed_spread(tmp_path: Path):
    meshes = tmp_path / "meshes"
    meshes.mkdir()
    trimesh.creation.icosphere(3, 0.5).export(meshes / "ball.ply")
    trimesh.creation.box((1.0, 0.5, 0.3)).export(meshes / "brick.obj")
    proto = tmp_path / "small.toml"
    proto.write_text('name = "small"\npaper = "test"\n[sampling]\nn = 4000\n[metrics]\nnames = ["chamfer_l1"]\n')
    cfg = tmp_path / "run.toml"
    cfg.write_text(f"""
[run]
out = "{tmp_path / 'out'}"
seed = 0
workers = 1
[dataset]
name = "folder"
path = "meshes"
[[methods]]
id = "oracle"
label = "noisy"
options = {{ sigma = 0.02 }}
seeds = [0, 1, 2]
[[methods]]
id = "oracle"
[protocols]
names = ["{proto}"]
""")
    assert main(["run", str(cfg), "--quiet", "--executor", "inline"]) == 0
    recs = {p.parts[-4]: json.loads(p.read_text()) for p in (tmp_path / "out" / "records").glob("*/small/ball/record.json")}
    assert set(recs) == {"noisy@seed0", "noisy@seed1", "noisy@seed2", "oracle"}
    assert [recs[f"noisy@seed{k}"]["seed"] for k in range(3)] == [0, 1, 2]
    cds = [recs[f"noisy@seed{k}"]["metrics"]["chamfer_l1"] for k in range(3)]
    assert len(set(cds)) == 3  # each seed drew its own noise
    run = load_run(tmp_path / "out")
    t = build_table(run, ["small"])
    (s,) = seed_spreads(run, t)
    assert s.method == "noisy" and s.seeds == (0, 1, 2) and s.n == 2 and s.seed_sd_mean > 0
