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


def _clean_tree(dst: Path) -> Path:
    """The files a clean clone has (tracked, plus untracked files git does not ignore), copied to ``dst``."""
    import shutil

    listed = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=ROOT,
                            capture_output=True, check=True).stdout.decode().split("\0")
    for rel in filter(None, listed):
        src = ROOT / rel
        if src.is_file():
            (dst / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst / rel)
    return dst


@pytest.mark.slow
def test_wheel_from_a_clean_tree_installs_and_runs(tmp_path):
    """A wheel built from a clean tree holds every package folder (bench/perf, the timing scripts, excluded);
    installed into a fresh virtual environment (dependencies from this one, not svrbench), every module
    imports from the installed copy and ``svrbench methods`` lists the methods."""
    import shutil
    import sysconfig
    import zipfile

    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("needs a git checkout to know the clean tree")
    src = _clean_tree(tmp_path / "src")
    dist = tmp_path / "dist"
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", "-w", str(dist),
                        str(src)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    (whl,) = dist.glob("svrbench-*.whl")
    names = zipfile.ZipFile(whl).namelist()
    packages = {str(Path(n).parent) for n in names if n.endswith("__init__.py")}
    expected = {"svrbench/" + p.parent.relative_to(ROOT).as_posix() for p in ROOT.glob("*/**/__init__.py")
                if p.parent.relative_to(ROOT).parts[0] in ("bench", "methods", "metrics", "datasets", "reports")
                and p.parent.relative_to(ROOT).parts[:2] != ("bench", "perf")}
    assert expected <= packages, sorted(expected - packages)
    assert not [n for n in names if n.startswith("svrbench/bench/perf")]
    assert "svrbench/bench/eval/protocols/onet.toml" in names and "svrbench/bench/render/rigs.toml" in names
    assert "svrbench/methods/presets/triposr.toml" in names and "svrbench/datasets/gso_subsets.toml" in names

    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    py = venv / "bin" / "python"
    site = Path(subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               capture_output=True, text=True, check=True).stdout.strip())
    # dependencies from this environment (a plain path line: its .pth files, e.g. the editable svrbench, do not run)
    (site / "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    r = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(site), str(whl)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    modules = sorted(n[:-3].replace("/", ".").removesuffix(".__init__") for n in names
                     if n.endswith(".py") and not n.endswith("__main__.py"))  # __main__ runs the CLI
    code = ("import importlib, sys\n"
            f"for m in {modules!r}:\n"
            "    mod = importlib.import_module(m)\n"
            f"    assert mod.__file__.startswith({str(site)!r}), (m, mod.__file__)\n"
            "from svrbench.bench.cli import main\n"
            "sys.exit(main(['methods']))\n")
    out = subprocess.run([str(py), "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "one2345-oracle" in out.stdout and "hull1v" in out.stdout and "triposr" in out.stdout
