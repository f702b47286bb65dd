"""The built wheel ships the recipes: every command works from an installed package, anywhere."""

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

from commandline import TINY

ROOT = Path(__file__).resolve().parents[1]


def test_an_installed_wheel_lists_shows_trains_and_evaluates_from_another_folder(tmp_path):
    src = tmp_path / "src"  # a copy: the build leaves nothing in the checkout
    shutil.copytree(ROOT / "marl_gn", src / "marl_gn", ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        if (ROOT / name).exists():
            shutil.copy(ROOT / name, src / name)
    wheels = tmp_path / "wheels"
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    build = [*pip, "wheel", "--no-deps", "--no-build-isolation", "-w", str(wheels), str(src)]
    subprocess.run(build, check=True, capture_output=True, timeout=300)
    (wheel,) = wheels.glob("marl_gn-*.whl")
    with zipfile.ZipFile(wheel) as zf:
        shipped = {Path(n).stem for n in zf.namelist() if n.startswith("marl_gn/recipes/")}
    assert shipped == {p.stem for p in (ROOT / "marl_gn" / "recipes").glob("*.yaml")}
    site = tmp_path / "site"
    subprocess.run([*pip, "install", "--no-deps", "--target", str(site), str(wheel)], check=True)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {**os.environ, "PYTHONPATH": str(site)}  # the installed copy before the checkout's

    def run(*code: str) -> subprocess.CompletedProcess:
        return subprocess.run(
            [sys.executable, *code], cwd=elsewhere, env=env, capture_output=True, text=True
        )

    where = run("-c", "import marl_gn; print(marl_gn.__file__)")
    assert where.stdout.strip().startswith(str(site)), where.stderr
    listed = run("-m", "marl_gn.cli", "recipes")
    assert listed.returncode == 0 and "quickstart" in listed.stdout.split(), listed.stderr
    shown = run("-m", "marl_gn.cli", "show", "quickstart")
    assert shown.returncode == 0 and "num_agents: 3" in shown.stdout, shown.stderr
    trained = run("-m", "marl_gn.cli", "train", "quickstart", *TINY, "run.dir=run", "--no-progress")
    assert trained.returncode == 0, trained.stderr
    assert (elsewhere / "run" / "checkpoint.pt").is_file()  # in the folder it ran from
    evaluated = run("-m", "marl_gn.cli", "evaluate", "run", "--episodes", "2", "--no-progress")
    assert evaluated.returncode == 0 and "normalized_score" in evaluated.stdout, evaluated.stderr
