"""Training runs: same seed same run, a killed run resumes to the same numbers, curriculum,
the CLI, and shipped/saved policies load and act."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest
import torch
from click.testing import CliRunner

from skysep.agents import checkpoint
from skysep.agents.policy import load_policy
from skysep.cli import main
from skysep.jobs.train import train
from skysep.training import TrainConfig

TINY_DGN = dict(
    algo="dgn",
    steps=480,
    agents=3,
    num_envs=8,
    pool_size=60,
    eval_scenarios=12,
    log_every=96,
    eval_every=192,
    checkpoint_every=96,
    agent_overrides={"encoder": [16, 16], "heads": 2, "head_dim": 4, "learning_starts": 64, "batch_size": 16},
)
TINY_MADDPG = dict(
    algo="maddpg",
    steps=192,
    num_envs=8,
    pool_size=40,
    eval_scenarios=8,
    log_every=64,
    eval_every=64,
    checkpoint_every=64,
    agent_overrides={"hidden": [16, 16], "learning_starts": 32, "batch_size": 16},
)
NOISY = ("wall_s", "env_steps_per_s", "updates_per_s")


def _metrics(run):
    return pd.read_csv(run / "metrics.csv").drop(columns=list(NOISY))


def _weights(run):
    return checkpoint.load(run / "policy.pt")[0]


def _same_weights(a, b):
    assert a.keys() == b.keys()
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=0, atol=0, msg=k)


@pytest.mark.parametrize("tiny", [TINY_DGN, TINY_MADDPG], ids=["dgn", "maddpg"])
def test_same_seed_same_run_and_resume_equals_uninterrupted(tmp_path, tiny):
    cfg = TrainConfig(**tiny)
    full = train(cfg, tmp_path / "a", progress=False)
    train(cfg, tmp_path / "b", progress=False)
    pd.testing.assert_frame_equal(_metrics(tmp_path / "a"), _metrics(tmp_path / "b"))
    _same_weights(_weights(tmp_path / "a"), _weights(tmp_path / "b"))
    # stopped after the first segment (a checkpoint), then resumed
    assert "stopped_at_segment" in train(cfg, tmp_path / "c", progress=False, stop_after_segments=1)
    resumed = train(cfg, tmp_path / "c", resume=True, progress=False)
    pd.testing.assert_frame_equal(_metrics(tmp_path / "a"), _metrics(tmp_path / "c"))
    _same_weights(_weights(tmp_path / "a"), _weights(tmp_path / "c"))
    assert resumed["final_eval"] == full["final_eval"] and full["updates"] > 0
    m = pd.read_csv(tmp_path / "a" / "metrics.csv")
    assert {"eval_los", "eval_solved", "return", "los", "env_steps_per_s"} <= set(m.columns)
    assert m["eval_los"].notna().sum() == 3 if tiny is TINY_DGN else m["eval_los"].notna().all()


@pytest.mark.parametrize("tiny", [TINY_DGN, TINY_MADDPG], ids=["dgn", "maddpg"])
def test_rollout_workers_same_run_on_every_engine_and_resumable(tmp_path, tiny):
    """Two rollout workers (actors), 3-step rounds: the run is the same in this process and in
    worker processes (Ray: tests/test_parallel.py), it resumes exactly, and it learns from what
    the workers collected (updates > 0, every segment has episodes)."""
    cfg = TrainConfig(**tiny, rollout_workers=2, rollout_steps=3)
    full = train(cfg, tmp_path / "a", progress=False)
    train(cfg, tmp_path / "b", progress=False, engine="process")
    pd.testing.assert_frame_equal(_metrics(tmp_path / "a"), _metrics(tmp_path / "b"))
    _same_weights(_weights(tmp_path / "a"), _weights(tmp_path / "b"))
    assert "stopped_at_segment" in train(cfg, tmp_path / "c", progress=False, stop_after_segments=1)
    train(cfg, tmp_path / "c", resume=True, progress=False)
    pd.testing.assert_frame_equal(_metrics(tmp_path / "a"), _metrics(tmp_path / "c"))
    assert full["updates"] > 0 and full["episodes"] > 0
    # not the classic loop's numbers: the workers draw their own episodes
    classic = train(TrainConfig(**tiny), tmp_path / "d", progress=False)
    assert classic["env_steps"] == full["env_steps"]
    assert not _metrics(tmp_path / "a")["return"].equals(_metrics(tmp_path / "d")["return"])
    with pytest.raises(Exception, match="needs rollout workers"):
        train(TrainConfig(**tiny), tmp_path / "e", progress=False, engine="process")
    with pytest.raises(Exception, match=r"num_envs \(8\) must be a multiple of rollout_workers \(3\)"):
        TrainConfig(**tiny, rollout_workers=3)


def test_a_run_killed_with_sigkill_resumes_to_the_same_numbers(tmp_path):
    cfg = dict(TINY_DGN, steps=960)
    code = (
        "import sys, json; from skysep.jobs.train import train; from skysep.training import TrainConfig; "
        "train(TrainConfig(**json.loads(sys.argv[1])), sys.argv[2], progress=False)"
    )
    env = {**os.environ, "PYTHONHASHSEED": "0"}
    proc = subprocess.Popen([sys.executable, "-c", code, json.dumps(cfg), str(tmp_path / "k")], env=env)
    ck = tmp_path / "k" / "checkpoint.pt"
    deadline = time.time() + 120
    while not ck.exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.05)
    time.sleep(0.3)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert ck.exists()
    checkpoint.load(ck)  # a kill never leaves a torn checkpoint (atomic rename)
    done = pd.read_csv(tmp_path / "k" / "metrics.csv")
    assert len(done) < 10  # it was killed mid-run
    train(TrainConfig(**cfg), tmp_path / "k", resume=True, progress=False)
    train(TrainConfig(**cfg), tmp_path / "ref", progress=False)
    pd.testing.assert_frame_equal(_metrics(tmp_path / "ref"), _metrics(tmp_path / "k"))
    _same_weights(_weights(tmp_path / "ref"), _weights(tmp_path / "k"))


def test_curriculum_init_from_and_zero_shot_agent_counts(tmp_path):
    cfg3 = TrainConfig(**TINY_DGN)
    train(cfg3, tmp_path / "n3", progress=False)
    cfg4 = TrainConfig(**{**TINY_DGN, "agents": 4, "steps": 96})
    train(cfg4, tmp_path / "n4", init_from=tmp_path / "n3", progress=False, stop_after_segments=None)
    pol, meta = load_policy(tmp_path / "n4")
    assert meta["env"]["config"]["agents"] == 4
    for n in (2, 5, 10):
        a = pol.act(np.zeros((3, n, meta["obs_dim"]), np.float32), np.zeros((3, n, n)))
        assert a.shape == (3, n)
    with pytest.raises(Exception, match="cannot initialise"):
        train(TrainConfig(**TINY_MADDPG), tmp_path / "bad", init_from=tmp_path / "n3", progress=False)


def test_existing_run_is_not_overwritten_and_resume_needs_a_run(tmp_path):
    from skysep.errors import InputError

    cfg = TrainConfig(**{**TINY_DGN, "steps": 96})
    train(cfg, tmp_path / "r", progress=False)
    before = (tmp_path / "r" / "policy.pt").read_bytes()
    with pytest.raises(InputError, match="already holds a run"):
        train(cfg, tmp_path / "r", progress=False)
    assert (tmp_path / "r" / "policy.pt").read_bytes() == before
    with pytest.raises(InputError, match="nothing to resume"):
        train(cfg, tmp_path / "empty", resume=True, progress=False)
    with pytest.raises(InputError, match="another configuration"):
        train(TrainConfig(**{**TINY_DGN, "steps": 192, "seed": 5}), tmp_path / "r", resume=True, progress=False)


def test_cli_train_and_resume(tmp_path):
    out = tmp_path / "cli"
    args = [
        "train",
        "dgn",
        "--steps",
        "64",
        "--num-envs",
        "8",
        "--pool-size",
        "40",
        "--log-every",
        "32",
        "--eval-every",
        "64",
        "--checkpoint-every",
        "32",
        "--no-progress",
        "--out",
        str(out),
    ]
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 0, r.output
    assert "held-out: LoS/episode" in r.output and (out / "policy.pt").exists()
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["train"]["steps"] == 64 and cfg["agent"]["heads"] == 8
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 2 and "already holds a run" in r.output
    r = CliRunner().invoke(main, ["train", "dgn", "--resume", "--out", str(out), "--steps", "999", "--no-progress"])
    assert r.exit_code == 2 and "differ" in r.output
    r = CliRunner().invoke(main, ["train", "maddpg", "--resume", "--out", str(out)])
    assert r.exit_code == 2 and "not 'maddpg'" in r.output
    r = CliRunner().invoke(main, ["train", "dgn", "--steps", "0", "--out", str(tmp_path / "z")])
    assert r.exit_code == 2


def test_bad_train_config_names_the_field():
    from skysep.errors import InputError

    with pytest.raises(InputError, match="algorithm"):
        TrainConfig(algo="ppo")
    with pytest.raises(InputError, match="multiples of log_every"):
        TrainConfig(log_every=1000, checkpoint_every=1500)
    with pytest.raises(InputError, match="agents"):
        TrainConfig(agents=1)


def _interrupt_after(monkeypatch, segments: int):
    """Ctrl-C during the segment after ``segments`` complete ones (a KeyboardInterrupt where the user pressed it)."""
    import skysep.jobs.train as job

    real, calls = job.run_segment, []

    def run_segment(*args, **kwargs):
        calls.append(1)
        if len(calls) > segments:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(job, "run_segment", run_segment)


TINY_CLI = ["--steps", "160", "--num-envs", "8", "--pool-size", "40", "--log-every", "32", "--eval-every", "160"]


def test_ctrl_c_says_where_the_last_checkpoint_is_and_how_to_resume(tmp_path, monkeypatch):
    out = tmp_path / "run"
    # checkpoints by env-steps only (--checkpoint-every-s 0) every 64: interrupted in segment 4, the last holds 64
    _interrupt_after(monkeypatch, 3)
    args = ["train", "dgn", *TINY_CLI, "--checkpoint-every", "64", "--checkpoint-every-s", "0", "--out", str(out)]
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 130, r.output
    assert "interrupted after env-step 96; the last checkpoint" in r.output and "holds env-step 64" in r.output
    assert f"skysep train dgn --out {out} --resume" in r.output and "Aborted" not in r.output
    monkeypatch.undo()
    r = CliRunner().invoke(main, ["train", "dgn", "--resume", "--out", str(out), "--no-progress"])
    assert r.exit_code == 0, r.output
    assert "trained dgn for 160 env-steps" in r.output and "96 of them in this session" in r.output


def test_checkpoints_come_by_wall_time_too(tmp_path, monkeypatch):
    """A checkpoint interval longer than the run loses the run to a Ctrl-C unless wall time also
    triggers one; a checkpoint written early changes no number of the finished run."""
    cfg = TrainConfig(**{**TINY_MADDPG, "steps": 256, "checkpoint_every": 256, "eval_every": 256})
    _interrupt_after(monkeypatch, 2)
    from skysep.jobs.train import Interrupted

    with pytest.raises(Interrupted) as info:
        train(cfg, tmp_path / "steps-only", progress=False, checkpoint_every_s=None)
    assert info.value.checkpoint_steps is None and "nothing to resume" in str(info.value)
    monkeypatch.undo()
    _interrupt_after(monkeypatch, 2)
    with pytest.raises(Interrupted) as info:
        train(cfg, tmp_path / "timed", progress=False, checkpoint_every_s=0.0)
    assert info.value.checkpoint_steps == 128  # every metrics row was due
    monkeypatch.undo()
    train(cfg, tmp_path / "timed", resume=True, progress=False)
    train(cfg, tmp_path / "whole", progress=False)
    pd.testing.assert_frame_equal(_metrics(tmp_path / "timed"), _metrics(tmp_path / "whole"))
    _same_weights(_weights(tmp_path / "timed"), _weights(tmp_path / "whole"))


def test_train_progress_says_what_it_does_before_the_first_step(tmp_path, monkeypatch):
    import skysep.progress as progress

    monkeypatch.setattr(progress, "PLAIN_EVERY_S", 0.0)
    monkeypatch.setattr(progress, "PLAIN_QUIET_S", 0.0)
    r = CliRunner().invoke(main, ["train", "dgn", "--steps", "64", *TINY_CLI[2:], "--out", str(tmp_path / "r")])
    assert r.exit_code == 0, r.output
    lines = r.output.splitlines()
    prep = next(
        k for k, ln in enumerate(lines) if ln.startswith("train dgn: generating 40 scenarios, building the env")
    )
    first_rate = next(k for k, ln in enumerate(lines) if "env-steps/s" in ln)
    assert prep < first_rate and "train dgn: done in" in r.output, r.output


def test_a_training_mix_adds_each_sets_own_split(tmp_path):
    """--scenarios: a set's train split trains beside the generated pool, its test split is held
    out beside theirs (ids prefixed by the set); a set of the other env, or with no manifest, is
    refused in one line naming it; the run records the sets and resumes with them."""
    import json as _json

    from skysep.errors import InputError
    from skysep.jobs.generate import generate_set
    from skysep.training import Trainer

    generate_set("enroute", tmp_path / "real", count=40, agents=2, seed=4)
    man = _json.loads((tmp_path / "real" / "manifest.json").read_text())
    cfg = TrainConfig(**{**TINY_MADDPG, "scenarios": [str(tmp_path / "real")]})
    plain = Trainer(TrainConfig(**TINY_MADDPG), num_envs=2, buffer=False)
    mixed = Trainer(cfg, num_envs=2, buffer=False)
    extra_train = [s.id for s in mixed.train_scen[len(plain.train_scen) :]]
    extra_test = [s.id for s in mixed.test_scen[len(plain.test_scen) :]]
    assert extra_train == [f"real/{i}" for i in man["split"]["train"]]
    assert extra_test == [f"real/{i}" for i in man["split"]["test"]][: cfg.eval_scenarios]
    assert [s.id for s in mixed.train_scen[: len(plain.train_scen)]] == [s.id for s in plain.train_scen]
    generate_set("uav", tmp_path / "uav", count=10, agents=3, seed=1)
    with pytest.raises(InputError, match=r"--scenarios .*uav: scenario 'uav-\d+' was made by 'uav-algorithm2'"):
        Trainer(TrainConfig(**{**TINY_MADDPG, "scenarios": [str(tmp_path / "uav")]}), num_envs=2, buffer=False)
    (tmp_path / "lone").mkdir()
    (tmp_path / "lone" / "scenarios.jsonl").write_bytes((tmp_path / "real" / "scenarios.jsonl").read_bytes())
    with pytest.raises(InputError, match=r"--scenarios .*lone: .*needs the manifest.json"):
        Trainer(TrainConfig(**{**TINY_MADDPG, "scenarios": [str(tmp_path / "lone")]}), num_envs=2, buffer=False)
    with pytest.raises(InputError, match="scenarios must be a list"):
        TrainConfig(**{**TINY_MADDPG, "scenarios": "real"})
    r = CliRunner().invoke(
        main,
        ["train", "maddpg", "--steps", "64", "--log-every", "64", "--eval-every", "64", "--checkpoint-every", "64",
         "--pool-size", "40", "--num-envs", "8", "--scenarios", str(tmp_path / "real"), "--no-progress",
         "--out", str(tmp_path / "run")],
    )  # fmt: skip
    assert r.exit_code == 0, r.output
    saved = _json.loads((tmp_path / "run" / "config.json").read_text())["train"]
    assert saved["scenarios"] == [str((tmp_path / "real").resolve())]
    cli_cfg = TrainConfig(algo="maddpg", pool_size=40, scenarios=[str((tmp_path / "real").resolve())])
    held_out = len(Trainer(cli_cfg, num_envs=2, buffer=False).test_scen)
    assert _json.loads((tmp_path / "run" / "summary.json").read_text())["test_scenarios"] == held_out
