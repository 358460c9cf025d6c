import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("name", ["datasets", "metrics", "methods", "bench", "reports"])
def test_no_top_level_module_shadows_others(name, tmp_path):
    # run from an empty folder so the repo root is not on sys.path
    code = f"import importlib.util as u, sys; s = u.find_spec({name!r}); print(s.origin if s else 'none')"
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True).stdout.strip()
    assert out == "none" or not out.startswith(str(ROOT)), f"{name} resolves into the repo: {out}"


def test_subpackages_map_to_top_level_folders():
    for pkg, folder in [("svrbench.bench", "bench"), ("svrbench.metrics", "metrics"), ("svrbench.methods", "methods"),
                        ("svrbench.datasets", "datasets"), ("svrbench.reports", "reports")]:
        spec = importlib.util.find_spec(pkg)
        assert Path(spec.origin).parent == ROOT / folder


def test_importing_the_packages_and_cli_help_is_light(tmp_path):
    code = ("import sys, svrbench.bench, svrbench.metrics, svrbench.methods, svrbench.datasets, svrbench.reports; "
            "from svrbench.bench.cli import _parser; _parser(['--help']); "
            "heavy = [m for m in ('open3d', 'torch', 'mitsuba', 'pymeshlab', 'pyrender', 'manifold3d') if m in sys.modules]; "
            "print(','.join(heavy))")
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == ""
