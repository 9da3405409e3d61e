"""`pip install .` and `pip install -e .` both give `forcealloc.formulations` (README, Layout).

Each install goes into a fresh virtual environment without pip of its own: the wheel (or the
PEP 660 editable wheel) is built by setuptools' build hooks, installed by the outer pip with
``--python --no-deps --no-index`` (no network), and the outer environment's site-packages
lends numpy, cvxpy, ... through PYTHONPATH.
"""

from __future__ import annotations

import os
import site
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

CHECK = """
import importlib.util, sys, pathlib
import forcealloc, forcealloc.formulations as f
assert importlib.util.find_spec("formulations") is None, "a top-level `formulations` was installed"
import forcealloc as fa
names = set(fa.methods()["name"])
assert {"socp_cone", "qp_pyramid", "lp_pyramid", "chen_reduced_qp"} <= names, names
fa.robots.chen_quadruped(); fa.examples.chen_crawl("I", samples=20)
print(pathlib.Path(forcealloc.__file__).resolve())
print(pathlib.Path(f.__file__).resolve())
"""


def _pip_supports_python_flag() -> bool:
    out = subprocess.run([sys.executable, "-m", "pip", "--version"], capture_output=True, text=True)
    try:
        major, minor = (int(x) for x in out.stdout.split()[1].split(".")[:2])
    except (IndexError, ValueError):
        return False
    return (major, minor) >= (22, 3)


@pytest.mark.skipif(not _pip_supports_python_flag(), reason="needs pip >= 22.3 for --python")
@pytest.mark.parametrize("editable", [False, True], ids=["wheel", "editable"])
def test_install_gives_forcealloc_formulations(tmp_path, editable):
    env_dir = tmp_path / "venv"
    venv.EnvBuilder(with_pip=False).create(env_dir)
    py = env_dir / ("Scripts/python.exe" if os.name == "nt" else "bin/python")
    # build with the outer environment's setuptools through the PEP 517/660 hooks (what
    # `pip install [-e] .` calls), then let pip install the wheel into the new venv
    hook = "build_editable" if editable else "build_wheel"
    wheels = tmp_path / "wheels"
    wheels.mkdir()
    out = subprocess.run([sys.executable, "-c", f"import setuptools.build_meta as b; "
                          f"print(b.{hook}({str(wheels)!r}))"],
                         check=True, cwd=ROOT, capture_output=True, text=True)
    wheel = wheels / out.stdout.strip().splitlines()[-1]
    subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps",
                    "--no-index", "-q", str(wheel)], check=True, cwd=tmp_path, capture_output=True)
    outer = [p for p in site.getsitepackages() + [sysconfig.get_paths()["purelib"]] if Path(p).is_dir()]
    envvars = dict(os.environ, PYTHONPATH=os.pathsep.join(outer), PYTHONNOUSERSITE="1")
    out = subprocess.run([str(py), "-c", CHECK], cwd=tmp_path, env=envvars,
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    core, forms = (Path(line) for line in out.stdout.split())
    if editable:
        assert core == ROOT / "forcealloc" / "__init__.py"
        assert forms == ROOT / "formulations" / "__init__.py"
    else:
        assert env_dir.resolve() in core.parents, core
        assert core.parent / "formulations" / "__init__.py" == forms
        assert (core.parent / "py.typed").is_file(), "the wheel lacks the PEP 561 marker"
