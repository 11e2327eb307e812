"""The core install (issue #28): ``pip install skysep`` has no torch, gymnasium, pettingzoo or
matplotlib, and detection, complexity, scenarios and BlueSky ``.scn`` files still work; every
command that needs an extra says which one in one line. Each command runs in a fresh interpreter
whose import system refuses those packages, as an interpreter without them would."""

from __future__ import annotations

import re
import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from skysep.extras import EXTRAS, missing_extra_message

ROOT = Path(__file__).resolve().parents[1]
OPTIONAL = ("torch", "gymnasium", "pettingzoo", "matplotlib", "stable_baselines3", "torchrl", "tensordict", "ray")

BLOCKED = textwrap.dedent(
    f"""
    import sys, importlib.abc

    class _Absent(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path, target=None):
            if name.split(".")[0] in {OPTIONAL!r}:
                raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)
            return None

    sys.meta_path.insert(0, _Absent())
    from skysep.cli import main
    sys.argv = ["skysep", *sys.argv[1:]]
    main()
    """
)


def _skysep(*args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", BLOCKED, *map(str, args)], capture_output=True, text=True)


def _pyproject() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


def _name(req: str) -> str:
    return re.split(r"[<>=\[ ;]", req, maxsplit=1)[0].lower().replace("-", "_")


def test_the_core_requires_no_optional_package_and_each_extra_provides_its_packages():
    project = _pyproject()["project"]
    core = {_name(r) for r in project["dependencies"]}
    assert not core & set(OPTIONAL), core & set(OPTIONAL)
    extras = project["optional-dependencies"]
    for package, extra in EXTRAS.items():
        names = {_name(r) for r in extras[extra]}
        assert package in names or (extra, package) == ("rllib", "tree") and "ray" in names, (package, extra)
    # the README's commands (dev.py: `all` for the demo, `test` for the suite) install every extra but traffic
    assert extras["all"] == ["skysep[rl,report,sb3,torchrl,ray,rllib,tensorboard]"] and "skysep[all]" in extras["test"]


def test_the_missing_extra_line_names_the_extra_and_leaves_unknown_modules_alone():
    line = missing_extra_message(ModuleNotFoundError("x", name="torch.nn"), "skysep train")
    assert line == "skysep train needs the 'rl' extra (torch is not installed): pip install 'skysep[rl]'"
    assert missing_extra_message(ModuleNotFoundError("x", name="matplotlib"), "skysep demo").endswith("skysep[report]'")
    assert missing_extra_message(ModuleNotFoundError("x", name="numpy"), "skysep detect") is None


@pytest.fixture(scope="module")
def trajectories(tmp_path_factory) -> Path:
    """Forty flights crossing one area for 40 minutes, three levels apart by 1000 ft."""
    rng = np.random.default_rng(0)
    rows = []
    for f in range(40):
        lat0, lon0, trk = 47 + rng.uniform(-0.5, 0.5), 8 + rng.uniform(-0.5, 0.5), rng.uniform(0, 360)
        t = np.arange(0, 2400, 30.0)
        d = 450 * 1852 / 3600 * t
        lat = lat0 + d * np.cos(np.radians(trk)) / 111e3
        lon = lon0 + d * np.sin(np.radians(trk)) / (111e3 * np.cos(np.radians(47)))
        rows.append(
            pd.DataFrame(
                {
                    "flight_id": f"F{f}",
                    "time": t,
                    "lat": lat,
                    "lon": lon,
                    "alt_ft": 35000 + 1000 * (f % 3),
                    "gs_kt": 450.0,
                    "trk_deg": trk,
                }
            )
        )
    path = tmp_path_factory.mktemp("light") / "traj.csv"
    pd.concat(rows).to_csv(path, index=False)
    return path


def test_detection_scenarios_and_scn_files_work_without_the_extras(trajectories, tmp_path):
    res = _skysep("detect", trajectories, "--time", 600)
    assert res.returncode == 0, res.stderr
    assert (
        re.search(r"40 aircraft at t=600: \d+ conflicts?", res.stderr) and "conflicts (most urgent first" in res.stdout
    )
    res = _skysep("generate", "uav", "--count", 6, "--scn", "--out", tmp_path / "uav")
    assert res.returncode == 0, res.stderr
    assert len(list((tmp_path / "uav" / "scn").glob("*.scn"))) == 6
    res = _skysep("generate", "enroute", "--count", 5, "--out", tmp_path / "enroute")
    assert res.returncode == 0, res.stderr
    assert len((tmp_path / "enroute" / "scenarios.jsonl").read_text().splitlines()) == 5


def test_complexity_writes_its_tables_and_page_and_says_the_figures_need_the_report_extra(trajectories, tmp_path):
    out = tmp_path / "cx"
    res = _skysep("complexity", trajectories, "--out", out)
    assert res.returncode == 0, res.stderr
    assert "figures skipped: matplotlib is not installed (pip install 'skysep[report]')" in res.stdout
    assert {"sector.csv", "summary.csv", "index.html", "config.json"} <= {p.name for p in out.iterdir()}
    assert not list(out.glob("*.png"))
    assert len(pd.read_csv(out / "sector.csv")) == 238  # 0 .. 2370 s (the last fix) at 10 s


@pytest.mark.parametrize(
    "args",
    [
        ("train", "dgn", "--out", "{tmp}/run", "--steps", "10"),
        ("evaluate", "mvp", "--scenarios", "{tmp}/none", "--out", "{tmp}/ev"),
        ("benchmark", "--out", "{tmp}/card"),
    ],
    ids=lambda a: a[0],
)
def test_a_command_of_the_rl_half_says_which_extra_in_one_line(args, tmp_path):
    res = _skysep(*(a.format(tmp=tmp_path) for a in args))
    assert res.returncode == 2
    assert res.stderr.strip().splitlines() == [
        f"error: skysep {args[0]} needs the 'rl' extra (torch is not installed): pip install 'skysep[rl]'"
    ]
    assert not (tmp_path / "run").exists() and not (tmp_path / "card").exists()
