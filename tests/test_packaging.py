"""The models travel with the package: a built wheel, installed without the checkout, plans behaviours.

The wheel is built from a copy of the checkout (so no build files land in it) by pip with the project's
own build backend (installed by the test extra, so the build needs no package index), unpacked as pip installs it, and imported with neither the checkout nor the editable
install on the path.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

from services.planner.behaviour.models import LEXICON, MODELS, PROBLEMS, SITUATIONS

ROOT = Path(__file__).resolve().parents[1]
SOURCES = ("pyproject.toml", "README.md", "sar", "shared", "services", "hddl")


def test_an_installed_wheel_finds_the_models(tmp_path: Path) -> None:
    source = tmp_path / "source"
    source.mkdir()
    for name in SOURCES:
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, source / name, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy(ROOT / name, source / name)
    built = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation"]
        + ["-w", str(tmp_path / "dist"), str(source)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert built.returncode == 0, built.stderr
    [wheel] = (tmp_path / "dist").glob("sar-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    model_files = [*MODELS, LEXICON, SITUATIONS, *PROBLEMS.glob("*.hddl")]
    assert {f"hddl/{p.relative_to(ROOT / 'hddl')}" for p in model_files} <= names

    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    # -S: no site processing, so neither the editable install's finder nor the checkout is importable;
    # the dependencies come from this environment's site-packages, listed after the installed copy.
    deps = next(p for p in map(Path, sys.path) if p.name == "site-packages")
    script = (
        "import services.planner.behaviour as B, services.planner.behaviour.models as M; "
        "print(B.__file__); print(M.HDDL_DIR); "
        "print(B.plan_behaviour('confirm', {'level': 1}).paper()['description'])"
    )
    ran = subprocess.run(
        [sys.executable, "-S", "-c", script],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
        env={"PYTHONPATH": f"{site}:{deps}", "PATH": "/usr/bin:/bin"},
    )
    assert ran.returncode == 0, ran.stderr
    module, models, description = ran.stdout.splitlines()
    assert Path(module).is_relative_to(site) and Path(models) == site / "hddl"
    assert description == "confirm by confirm-l1"
