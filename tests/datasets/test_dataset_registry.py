"""Every loader is registered, declares its frame, version and licence (DatasetSpec), and a `svrbench run`
config can name it: `[dataset] name = ..., path = ..., options = {...}` reaches the loader."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from svrbench.bench.core.frames import frame_matrix
from svrbench.datasets.registry import DATASETS, dataset_class
from svrbench.datasets.spec import DatasetSpec

NEW = ("pix3d", "omniobject3d", "objaverse", "3d-future")


@pytest.mark.parametrize("name", NEW)
def test_loader_declares_spec(name):
    cls = dataset_class(name)
    spec = cls.spec
    assert isinstance(spec, DatasetSpec) and spec.name == cls.name == name
    assert cls.frame == spec.frame and cls.version == spec.version and cls.attribution == spec.attribution
    assert spec.licence and spec.source and spec.layout
    m = frame_matrix(spec.frame)
    assert np.isclose(abs(np.linalg.det(m)), 1.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        spec.name = "x"


def test_registry_lists_every_loader():
    for name in ("synthetic", "folder", "gso", *NEW):
        assert name in DATASETS.names()


def test_run_config_names_the_new_loaders(tmp_path):
    from test_future3d import MID, _write_future

    from svrbench.bench.harness.config import load_config
    from svrbench.bench.harness.runner import Runner

    _write_future(tmp_path)
    cfg = tmp_path / "run.toml"
    cfg.write_text(f'[run]\nout = "{tmp_path / "out"}"\n[dataset]\nname = "3d-future"\npath = "3D-FUTURE-model"\n'
                   'options = {super_categories = ["chair"]}\n[[methods]]\nid = "oracle"\n'
                   '[protocols]\nnames = ["onet"]\n')
    r = Runner(load_config(cfg), progress=False, check_methods=False)
    assert r.dataset.name == "3d-future" and [i.id for i in r.items] == [MID]
    cfg.write_text(cfg.read_text().replace("super_categories", "super_categorie"))
    from svrbench.bench.core.errors import InputError

    with pytest.raises(InputError, match="did you mean 'super_categories'"):
        Runner(load_config(cfg), progress=False, check_methods=False)


def test_run_config_names_pix3d(tmp_path):
    from scipy.spatial.transform import Rotation
    from test_pix3d import _write_pix3d

    from svrbench.bench.harness.config import load_config
    from svrbench.bench.harness.runner import Runner

    (tmp_path / "pix3d").mkdir()
    _write_pix3d(tmp_path / "pix3d", Rotation.from_euler("y", 30, degrees=True).as_matrix())
    (tmp_path / "pix3d" / "s1_test.json").write_text(json.dumps({"images": [{"file_name": "img/chair/0001.png"}]}))
    cfg = tmp_path / "run.toml"
    cfg.write_text(f'[run]\nout = "{tmp_path / "out"}"\n[dataset]\nname = "pix3d"\npath = "pix3d"\n'
                   'options = {categories = ["chair"], split = "s1_test.json"}\n[[methods]]\nid = "oracle"\n'
                   '[protocols]\nnames = ["meshrcnn_pix3d"]\n')
    r = Runner(load_config(cfg), progress=False, check_methods=False)
    (it,) = r.items
    assert it.id == "chair_0001" and it.camera is not None and r.dataset.reference_view(it).source == "photo"
