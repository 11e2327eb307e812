"""The terminal as a scripting user and a reader at 80 columns see it (issue 31): help that is
never cut, plain progress lines off a TTY, policy names in full, counts that read right, one
numbering for episodes, Ctrl-C that says how to resume, CSV errors that name the line, and an
output folder that never deletes what the user put into it."""

from __future__ import annotations

import io
import json
import os
import re
import subprocess
import sys

import pandas as pd
import pytest
from click.testing import CliRunner

from skysep.cli import main


def _cli(*args, **kw):
    return CliRunner().invoke(main, [str(a) for a in args], **kw)


def test_help_lists_every_command_in_full_at_80_columns():
    env = {**os.environ, "COLUMNS": "80"}
    res = subprocess.run(
        [sys.executable, "-m", "skysep.cli", "--help"], capture_output=True, text=True, env=env, check=True
    )
    commands = res.stdout.split("Commands:")[1].strip().splitlines()
    names = [line.split()[0] for line in commands]
    assert names == [
        "benchmark", "bluesky", "complexity", "demo", "detect", "distil", "evaluate", "generate", "replay", "train",
        "whatif",
    ]  # fmt: skip
    assert not any(line.rstrip().endswith(("...", "…")) for line in commands), commands  # click's cut
    assert all(len(line) <= 80 for line in res.stdout.splitlines())


@pytest.mark.parametrize(
    "command",
    [
        [],
        ["detect"],
        ["complexity"],
        ["generate"],
        ["evaluate"],
        ["benchmark"],
        ["replay"],
        ["train"],
        ["distil"],
        ["demo"],
        ["whatif"],
    ],
)
def test_no_restructured_text_markup_in_any_help(command):
    out = _cli(*command, "--help").output
    assert "``" not in out and not re.search(r"`[a-z]", out), out


def test_policy_names_are_never_cut_at_80_columns():
    from rich.console import Console

    from skysep.report.terminal import print_summary

    summ = pd.DataFrame(
        {
            "policy": ["none", "maddpg-enroute", "maddpg-enroute+shield"],
            "episodes": [1000, 1000, 1000],
            "solved_pct": [0.0, 99.4, 99.5],
            "los_per_episode": [1.0, 0.0, 0.003],
            "nmac_per_episode": [0.0, 0.0, 0.0],
            "episodes_with_new_conflicts_pct": [0.0, 2.0, float("nan")],
            "track_dist_within_1nm_pct": [float("nan"), 35.7, 36.0],
            "return": [-3.0, -1.2, -1.25],
        }
    )
    buf = io.StringIO()
    print_summary([("en-route pairs", summ), ("again", summ)], console=Console(file=buf, width=80))
    text = buf.getvalue()
    assert "maddpg-enroute+shield" in text and text.count("maddpg-enroute ") >= 2
    assert "1,000" in text and "–" in text and "nan" not in text  # thousands, and no NaN cells
    assert all(len(line) <= 80 for line in text.splitlines())
    assert "en-route pairs" in text and "again" in text
    # a run folder's path as the policy: it folds, and no number is squeezed ("1,0…", "99…")
    long = summ.assign(policy=["/home/me/runs/maddpg-real-mix-seed-0/policy.pt+shield", "mvp", "vo"])
    buf = io.StringIO()
    print_summary(long, console=Console(file=buf, width=80))
    text = buf.getvalue()
    assert "…" not in text and text.count("1,000") == 3 and "99.4" in text and "0.003" in text
    lines = text.splitlines()
    first = next(k for k, line in enumerate(lines) if line.lstrip().startswith("/home"))
    last = next(k for k, line in enumerate(lines) if line.lstrip().startswith("mvp"))
    name = "".join(line.strip().split("  ")[0] for line in lines[first:last])  # the policy column's pieces
    assert name == "/home/me/runs/maddpg-real-mix-seed-0/policy.pt+shield"
    assert all(len(line) <= 80 for line in text.splitlines())


def test_counts_read_right():
    from skysep.cli import _count

    assert _count(1, "conflict") == "1 conflict"
    assert _count(0, "replay page") == "0 replay pages"
    assert _count(10556, "conflict") == "10,556 conflicts"


def test_long_work_off_a_terminal_prints_plain_progress_lines(tmp_path, monkeypatch):
    """CliRunner's streams are not TTYs, as a CI log or nohup's are: the bar gives way to lines."""
    import skysep.progress as progress

    monkeypatch.setattr(progress, "PLAIN_EVERY_S", 0.0)
    monkeypatch.setattr(progress, "PLAIN_QUIET_S", 0.0)
    r = CliRunner().invoke(main, ["generate", "uav", "--count", "30", "--seed", "1", "--out", str(tmp_path / "u")])
    assert r.exit_code == 0, r.output
    lines = [ln for ln in r.output.splitlines() if ln.startswith("skysep generate uav")]
    assert re.match(r"skysep generate uav: \d+/30 \(\d+ %\), 0:0\d elapsed$", lines[0]), r.output
    assert "skysep generate uav: 30/30 (100 %)" in r.output and lines[-1].startswith("skysep generate uav: done in ")
    assert "30 uav scenarios" in r.output and "with 16 s of look-ahead" in r.output  # the statistics, explained


def test_plain_lines_come_at_stage_changes_and_at_most_every_interval(monkeypatch):
    import time

    import skysep.progress as progress
    from skysep.progress import Progress

    monkeypatch.setattr(progress, "PLAIN_QUIET_S", 0.0)
    buf = io.StringIO()
    with Progress("job", total=100, plain=True, every_s=3600.0, stream=buf) as p:
        for k in range(100):
            p.update(completed=k)
        p.update(description="stage two")
        p.update(advance=1)
    lines = buf.getvalue().splitlines()
    assert [ln.split(",")[0] for ln in lines] == ["job: 0/100 (0 %)", "stage two: 99/100 (99 %)", "job: done in 0:00"]
    buf = io.StringIO()
    with Progress("job", total=4, plain=True, every_s=0.0, stream=buf) as p:
        for _ in range(4):
            p.update(advance=1, note="x 1")
    lines = buf.getvalue().splitlines()
    assert [ln.split(",")[0] for ln in lines[-5:]] == [f"job: {k}/4 ({25 * k} %)" for k in (1, 2, 3, 4)] + [
        "job: done in 0:00"
    ]
    assert "x 1" in lines[-2]
    buf = io.StringIO()
    with pytest.raises(RuntimeError), Progress("job", plain=True, stream=buf) as p:
        raise RuntimeError
    assert "done" not in buf.getvalue()  # a failed job does not say it is done
    # a stage that runs on without news still shows it is alive; a quick job, or one that fails on
    # its input at once, prints no progress at all (its error is its only line)
    monkeypatch.setattr(progress, "PLAIN_QUIET_S", 0.2)
    monkeypatch.setattr(progress, "PLAIN_HEARTBEAT_S", 0.3)
    buf = io.StringIO()
    with Progress("slow", plain=True, stream=buf) as p:
        p.update(description="one long stage")
        time.sleep(0.9)
    lines = buf.getvalue().splitlines()
    assert 2 <= len(lines) <= 5 and lines[0].startswith("one long stage, 0:00 elapsed"), lines
    assert lines[-1].startswith("slow: done in"), lines
    buf = io.StringIO()
    with Progress("quick", total=3, plain=True, stream=buf) as p:
        p.update(advance=3)
    assert buf.getvalue() == ""


def test_episodes_have_one_numbering(tmp_path):
    from skysep.jobs.evaluate import evaluate, replay_from_run
    from skysep.jobs.generate import generate_set

    generate_set("uav", tmp_path / "u", count=9, agents=2, seed=4)
    evaluate(["none"], tmp_path / "u", tmp_path / "ev", replays=0)
    ids = pd.read_csv(tmp_path / "ev" / "episodes.csv")["scenario"].unique().tolist()
    page = replay_from_run(tmp_path / "ev", 7)
    assert page.name == f"replay-none-{ids[6]}.html" and ids[6].endswith("7")  # episode 7 is the 7th id
    assert replay_from_run(tmp_path / "ev", ids[6]) == page


def test_evaluate_out_never_deletes_files_skysep_did_not_write(tmp_path):
    from skysep.jobs.generate import generate_set

    generate_set("uav", tmp_path / "u", count=6, agents=2, seed=4)
    args = ["evaluate", "none", "--scenarios", tmp_path / "u", "--out", tmp_path / "ev", "--replays", "0"]
    assert _cli(*args).exit_code == 0
    assert _cli(*args).exit_code == 0  # a rerun replaces its own earlier run
    (tmp_path / "ev" / "my-notes.txt").write_text("mine")
    r = _cli(*args)
    assert r.exit_code == 2 and "my-notes.txt" in r.output and "did not write" in r.output, r.output
    assert (tmp_path / "ev" / "my-notes.txt").read_text() == "mine"
    marker = json.loads((tmp_path / "ev" / ".skysep-output").read_text())
    assert "summary.csv" in marker["files"] and "my-notes.txt" not in marker["files"]
    assert _cli(*args, "--force").exit_code == 0
    assert not (tmp_path / "ev" / "my-notes.txt").exists()


@pytest.mark.parametrize(
    "text, expected",
    [
        ("flight_id,lat,lon,alt_ft,gs_kt,trk_deg\nA,52,4,33000,450,90\nB,52,4.5,33000\n", "line 3 has 4 fields, fewer"),
        ("flight_id,lat,lon,alt_ft,gs_kt,trk_deg\nA,52,4,33000,450,90\n\nB,52,4.5,33000,450,270,9\n", "line 4 has 7"),
        ("flight_id;lat;lon;alt_ft;gs_kt;trk_deg\nA;52;4;33000;450;90\n", "is semicolon-separated"),
        ("flight_id\tlat\tlon\talt_ft\tgs_kt\ttrk_deg\nA\t52\t4\t33000\t450\t90\n", "is tab-separated"),
        ('flight_id,lat,lon,alt_ft,gs_kt,trk_deg\n"A,1",52,4,33000,450,90\nB,52,4.5,33000,450\n', "line 3 has 5"),
    ],
)
def test_detect_names_the_line_of_a_malformed_csv(tmp_path, text, expected):
    p = tmp_path / "snap.csv"
    p.write_text(text)
    r = _cli("detect", p)
    assert r.exit_code == 2 and expected in r.output and "tokeniz" not in r.output, r.output
    assert len(r.output.strip().splitlines()) == 1


def test_a_quoted_comma_and_blank_lines_are_fine(tmp_path):
    p = tmp_path / "snap.csv"
    p.write_text('flight_id,lat,lon,alt_ft,gs_kt,trk_deg\n"A,1",52,4,33000,450,90\n\n B ,52,4.5,33000,450,270\n')
    r = _cli("detect", p)
    assert r.exit_code == 0 and "2 aircraft: 1 conflict," in r.output, r.output


def test_agents_is_refused_for_maddpg(tmp_path):
    r = _cli("train", "maddpg", "--agents", "4", "--out", tmp_path / "run")
    assert r.exit_code == 2 and "--agents is a dgn option" in r.output
    assert not (tmp_path / "run").exists()
