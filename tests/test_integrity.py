"""Output folders are one unit: a killed or repeated run leaves the old complete run or the new
one, never a mix; stale temporaries are cleaned; files honour the umask; foreign folders are
refused unless forced."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest
from click.testing import CliRunner

from skysep.cli import main
from skysep.files import OUTPUT_MARKER, atomic_dir, write_text


def _complete_generate(folder):
    """(seed, count) of a complete `skysep generate` folder, or None if it is not one."""
    try:
        man = json.loads((folder / "manifest.json").read_text())
        lines = (folder / "scenarios.jsonl").read_text().strip().splitlines()
        geo = (folder / "geometry.csv").read_text().strip().splitlines()
    except (OSError, ValueError):
        return None
    ok = (folder / OUTPUT_MARKER).is_file() and len(lines) == man["count"] and len(geo) - 1 >= man["count"]
    ok &= all(json.loads(line)["seed"] == man["seed"] for line in lines)
    return (man["seed"], man["count"]) if ok else None


def test_killed_generate_leaves_the_old_or_the_new_run(tmp_path):
    out = tmp_path / "set"
    assert (
        CliRunner().invoke(main, ["generate", "uav", "--count", "30", "--seed", "1", "--out", str(out)]).exit_code == 0
    )
    old = _complete_generate(out)
    assert old == (1, 30)
    seen = []
    for k, delay in enumerate((0.3, 0.8, 1.2, 1.6, 2.0, 2.6, 3.2, 4.5)):
        sig = signal.SIGKILL if k % 2 == 0 else signal.SIGINT
        p = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "skysep.cli",
                "generate",
                "uav",
                "--count",
                "4000",
                "--seed",
                str(10 + k),
                "--out",
                str(out),
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        time.sleep(delay)
        p.send_signal(sig)
        p.wait()
        state = _complete_generate(out)
        assert state is not None, f"kill {k} after {delay} s left a mixed or half folder"
        seen.append(state)
    assert all(s in {(1, 30)} | {(10 + k, 4000) for k in range(8)} for s in seen)
    # the next run removes what the killed ones left behind
    assert (
        CliRunner().invoke(main, ["generate", "uav", "--count", "5", "--seed", "3", "--out", str(out)]).exit_code == 0
    )
    assert _complete_generate(out) == (3, 5)
    assert not list(tmp_path.glob(".set.*")), list(tmp_path.glob(".set.*"))


def test_a_rerun_leaves_nothing_of_the_previous_one(tmp_path):
    out = tmp_path / "g"
    run = lambda *a: CliRunner().invoke(main, ["generate", "enroute", *a, "--out", str(out)])  # noqa: E731
    assert run("--count", "20", "--seed", "1", "--scn").exit_code == 0
    assert len(list((out / "scn").glob("*.scn"))) == 20
    assert run("--count", "5", "--seed", "2").exit_code == 0
    assert not (out / "scn").exists() and _complete_generate(out) == (2, 5)
    c = tmp_path / "c"
    assert CliRunner().invoke(main, ["complexity", "--out", str(c)]).exit_code == 0
    assert (c / "communities.csv").is_file()
    assert CliRunner().invoke(main, ["complexity", "--out", str(c), "--communities-every-s", "0"]).exit_code == 0
    assert not (c / "communities.csv").exists() and "communities.csv" not in (c / "index.html").read_text()


def test_foreign_folders_are_refused_unless_forced(tmp_path):
    mine = tmp_path / "notes"
    mine.mkdir()
    (mine / "thesis.tex").write_text("precious")
    r = CliRunner().invoke(main, ["generate", "uav", "--count", "5", "--out", str(mine)])
    assert r.exit_code == 2 and "did not write" in r.output and (mine / "thesis.tex").read_text() == "precious"
    r = CliRunner().invoke(main, ["generate", "uav", "--count", "5", "--out", str(mine), "--force"])
    assert r.exit_code == 0 and not (mine / "thesis.tex").exists() and _complete_generate(mine) == (0, 5)
    (tmp_path / "afile").write_text("x")
    r = CliRunner().invoke(main, ["generate", "uav", "--count", "5", "--out", str(tmp_path / "afile")])
    assert r.exit_code == 2 and "is a file" in r.output


@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_outputs_honour_the_umask(tmp_path, umask, mode):
    old = os.umask(umask)
    try:
        with atomic_dir(tmp_path / "o") as d:
            write_text("x", d / "a.txt")
            write_text("y", d / "sub" / "b.txt")
    finally:
        os.umask(old)
    assert (tmp_path / "o" / "a.txt").stat().st_mode & 0o777 == mode
    assert (tmp_path / "o").stat().st_mode & 0o777 == 0o777 & ~umask
    assert (tmp_path / "o" / "sub" / "b.txt").stat().st_mode & 0o777 == mode


def test_a_failed_run_keeps_the_old_folder(tmp_path):
    with atomic_dir(tmp_path / "o") as d:
        write_text("old", d / "a.txt")
    with pytest.raises(RuntimeError):
        with atomic_dir(tmp_path / "o") as d:
            write_text("new", d / "a.txt")
            raise RuntimeError("the run failed")
    assert (tmp_path / "o" / "a.txt").read_text() == "old"
    assert not list(tmp_path.glob(".o.*"))


def test_a_read_only_install_imports_and_detects(tmp_path):
    """A shared install another user cannot write (no numba cache folder anywhere): still works."""
    import shutil
    import stat

    import skysep

    src = tmp_path / "site"
    shutil.copytree(
        os.path.dirname(skysep.__file__), src / "skysep", ignore=shutil.ignore_patterns("__pycache__", "*.pt")
    )
    home = tmp_path / "home"
    home.mkdir()
    for p in [src, home, *src.rglob("*")]:
        p.chmod(p.stat().st_mode & ~(stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH))
    code = (
        "from skysep.conflicts.detection import detect; from skysep.scenarios.synthetic import random_box; "
        "s = random_box(300, 50, seed=1); print(len(detect(s, method='pruned')), len(detect(s, method='brute')))"
    )
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    env.update(HOME=str(home), PYTHONPATH=str(src), PYTHONDONTWRITEBYTECODE="1", XDG_CACHE_HOME=str(home / ".cache"))
    as_other = (lambda: os.setuid(65534)) if os.geteuid() == 0 else None  # root writes anywhere: be "nobody"
    if as_other is not None:
        tmp_path.chmod(0o755)
    r = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, preexec_fn=as_other, cwd="/", timeout=300
    )
    assert r.returncode == 0, r.stderr[-2000:]
    a, b = r.stdout.split()
    assert a == b and int(a) > 0


def _complete_complexity(folder):
    """The seed of a complete `skysep complexity` folder, or None."""
    try:
        cfg = json.loads((folder / "config.json").read_text())
        sector = (folder / "sector.csv").read_text().strip().splitlines()
        page = (folder / "index.html").read_text()
    except (OSError, ValueError):
        return None
    ok = (folder / OUTPUT_MARKER).is_file() and len(sector) - 1 == cfg["n_steps"] and "</html>" in page
    ok &= all((folder / f"{k}.png").is_file() for k in ("occupancy", "edge_density", "strength", "clustering", "nnd"))
    return cfg["seed"] if ok else None


def test_killed_complexity_leaves_the_old_or_the_new_run(tmp_path):
    out = tmp_path / "cx"
    assert CliRunner().invoke(main, ["complexity", "--out", str(out), "--seed", "1"]).exit_code == 0
    assert _complete_complexity(out) == 1
    for k, delay in enumerate((0.5, 1.5, 2.5, 3.5, 5.0)):
        sig = signal.SIGKILL if k % 2 == 0 else signal.SIGINT
        p = subprocess.Popen(
            [sys.executable, "-m", "skysep.cli", "complexity", "--out", str(out), "--seed", str(10 + k)],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        time.sleep(delay)
        p.send_signal(sig)
        p.wait()
        assert _complete_complexity(out) in {1} | {10 + j for j in range(k + 1)}, f"kill {k} after {delay} s"
    assert CliRunner().invoke(main, ["complexity", "--out", str(out), "--seed", "2"]).exit_code == 0
    assert _complete_complexity(out) == 2 and not list(tmp_path.glob(".cx.*"))
