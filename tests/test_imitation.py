"""DAgger from the search planner (``skysep distil``, :mod:`skysep.imitation`): the student learns
the teacher's labels, the run folder resumes to the same numbers, bad options are one line."""

import json

import numpy as np
import pytest
import torch

from skysep.agents import checkpoint
from skysep.agents.dgn import DGN, DgnConfig
from skysep.agents.policy import load_policy
from skysep.errors import InputError
from skysep.evaluation.episodes import episode_table, policy_env
from skysep.imitation import DistilConfig, Distiller
from skysep.jobs.distil import distil
from skysep.jobs.train import Interrupted
from skysep.scenarios.uav import UavConfig, generate_uav

TINY = dict(states=60, groups=((2, "random", 1), (3, "fixed", 1)), epochs=2, final_epochs=2, iterations=2)


def test_clone_update_fits_the_teachers_labels_and_ignores_the_padding():
    """Cross-entropy on the masked agents only: a label on a padding slot changes nothing; repeated
    steps on one batch drive the agreement with its labels to 1."""
    rng = np.random.default_rng(0)
    batch = {
        "obs": rng.uniform(-1, 1, (16, 3, 5)).astype(np.float32),
        "adj": np.ones((16, 3, 3), np.float32),
        "act": rng.integers(0, 3, (16, 3)),
        "mask": np.array([[1, 1, 0]] * 16, np.float32),
    }
    fast = DgnConfig(lr=1e-3)
    a, b = DGN(5, 3, fast, seed=1), DGN(5, 3, fast, seed=1)
    other = {**batch, "act": np.where(batch["mask"] > 0, batch["act"], (batch["act"] + 1) % 3)}
    out_a, out_b = a.clone_update(batch), b.clone_update(other)
    assert out_a == out_b
    for pa, pb in zip(a.net.parameters(), b.net.parameters()):
        torch.testing.assert_close(pa, pb)
    for _ in range(300):
        out = a.clone_update(batch)
    assert out["agreement"] == 1.0 and out["ce"] < 0.1


def test_a_distil_run_writes_a_dgn_policy_that_plays_any_n(tmp_path):
    """A tiny run: one metrics row per iteration (the teacher rolls out first, the student after,
    each on fresh scenarios), a policy file that loads as a DGN of the graph observation and plays
    a 5-UAV set it never saw."""
    summary = distil(DistilConfig(**TINY), tmp_path / "run")
    rows = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert rows == summary and summary["iterations"] == 2 and summary["states"] > 0
    import pandas as pd

    m = pd.read_csv(tmp_path / "run" / "metrics.csv")
    assert m["rollout"].tolist() == ["teacher", "student"] and np.isnan(m["agreement"][0])
    assert (m["data_states"].diff().dropna() > 0).all() and m["agreement"][1] > 0
    policy, meta = load_policy(tmp_path / "run")
    assert meta["kind"] == "dgn" and meta["env"]["config"]["obs"] == "graph" and meta["teacher"] == "search"
    scen = generate_uav(3, UavConfig(agents=5, cpa_side="random"), seed=4)
    table = episode_table(policy_env(meta, scen), policy)
    assert len(table) == 15 and table["agents"].eq(5).all()


def test_a_killed_distil_run_resumes_to_the_same_policy(tmp_path, monkeypatch):
    """Killed after its first iteration and resumed, a run ends with the weights and metrics of the
    run that was never stopped; a resumed run with other options, or nothing to resume, is refused."""
    whole = tmp_path / "whole"
    distil(DistilConfig(**TINY), whole)
    real = Distiller.step
    calls = {"n": 0}

    def stop_second(self):
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt
        return real(self)

    monkeypatch.setattr(Distiller, "step", stop_second)
    cut = tmp_path / "cut"
    with pytest.raises(Interrupted, match=r"holds iteration 1\. Resume with: skysep distil --out .* --resume"):
        distil(DistilConfig(**TINY), cut)
    monkeypatch.setattr(Distiller, "step", real)
    with pytest.raises(InputError, match="another configuration"):
        distil(DistilConfig(**{**TINY, "epochs": 3}), cut, resume=True)
    with pytest.raises(InputError, match="already holds a run"):
        distil(DistilConfig(**TINY), cut)
    distil(DistilConfig(**TINY), cut, resume=True)
    t_whole, m_whole = checkpoint.load(whole / "policy.pt")
    t_cut, m_cut = checkpoint.load(cut / "policy.pt")
    for k in t_whole:
        torch.testing.assert_close(t_whole[k], t_cut[k])
    strip = lambda rows: [{k: v for k, v in r.items() if not k.endswith("_s")} for r in rows]  # noqa: E731
    assert strip(m_whole["metrics"]) == strip(m_cut["metrics"])
    with pytest.raises(InputError, match="nothing to resume"):
        distil(DistilConfig(**TINY), tmp_path / "empty", resume=True)


@pytest.mark.parametrize(
    "bad, match",
    [
        (dict(iterations=0), "iterations must be an integer >= 1"),
        (dict(states=1.5), "states must be an integer >= 1"),
        (dict(groups=((1, "random", 1),)), r"each group must be \(agents 2-64"),
        (dict(groups=((3, "left", 1),)), "cpa_side fixed|random"),
        (dict(groups=()), "at least one"),
        (dict(env_overrides={"sensing_m": -1.0}), "distil: UavCompoundConfig.sensing_m"),
        (dict(agent_overrides={"lr": 0.0}), "distil: DgnConfig.lr"),
    ],
)
def test_bad_distil_options_are_one_line(bad, match):
    with pytest.raises(InputError, match=match):
        DistilConfig(**bad)


def test_the_teacher_needs_turn_actions():
    with pytest.raises(InputError, match="the search teacher turns left, straight or right"):
        Distiller(DistilConfig(env_overrides={"actions": "offset"}))


def test_the_distil_command_parses_groups_and_refuses_bad_ones_in_one_line(tmp_path):
    from click.testing import CliRunner

    from skysep.cli import main

    for bad in ("3-random", "x:random", "3:random:4:1", "3:sideways"):
        r = CliRunner().invoke(main, ["distil", "--out", str(tmp_path / "r"), "--group", bad])
        assert r.exit_code == 2 and "Traceback" not in r.output, r.output
        assert r.output.count("\n") == 1 and ("--group" in r.output or "cpa_side fixed|random" in r.output), r.output
    r = CliRunner().invoke(
        main,
        ["distil", "--out", str(tmp_path / "ok"), "--group", "2:random", "--group", "2:fixed:2", "--states", "20",
         "--iterations", "1", "--epochs", "1", "--final-epochs", "1"],
    )  # fmt: skip
    assert r.exit_code == 0, r.output
    cfg = json.loads((tmp_path / "ok" / "config.json").read_text())["distil"]
    assert cfg["groups"] == [[2, "random", 1], [2, "fixed", 2]] and "iteration 1/1" in r.output


def test_a_damaged_distil_checkpoint_is_one_line_naming_the_file(tmp_path):
    """A truncated or hand-edited checkpoint.pt is refused on --resume with one line that names
    it (the file's digest), never a traceback or a half-loaded run."""
    from click.testing import CliRunner

    from skysep.cli import main

    run = tmp_path / "run"
    args = ["distil", "--out", str(run), "--group", "2:random", "--states", "20", "--iterations", "2",
            "--epochs", "1", "--final-epochs", "1"]  # fmt: skip
    assert CliRunner().invoke(main, args).exit_code == 0
    ck = run / "checkpoint.pt"
    data = ck.read_bytes()
    for damaged in (data[: len(data) // 2], data[:-40] + b"x" * 40):
        ck.write_bytes(damaged)
        r = CliRunner().invoke(main, [*args, "--resume"])
        assert r.exit_code == 2 and "Traceback" not in r.output and str(ck) in r.output, r.output
        assert r.output.count("\n") == 1, r.output


def test_the_commands_defaults_are_the_configs():
    """``skysep distil`` with no options runs ``DistilConfig()`` (the shipped dgn-uav's run)."""
    from skysep.cli import main

    params = {p.name: p.default for p in main.commands["distil"].params}
    cfg = DistilConfig()
    for name in ("seed", "iterations", "states", "epochs", "final_epochs"):
        assert params[name] == getattr(cfg, name), name
