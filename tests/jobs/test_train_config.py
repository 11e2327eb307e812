"""``skysep train --config run.toml`` and experiment logging (issue #28): a run folder's resolved
``run.toml`` runs the same run again; command-line options override the file; a wrong file is one
line naming the file and the key; every metrics row reaches TensorBoard, W&B and MLflow as
``metrics.csv`` holds it (W&B and MLflow through stand-ins with their call signatures: neither is
installed here)."""

from __future__ import annotations

import importlib.machinery
import sys
import tomllib
import types

import pandas as pd
import pytest
from click.testing import CliRunner

from skysep.cli import main
from skysep.errors import InputError
from skysep.jobs.runfile import read_run_toml
from skysep.jobs.tracking import LoggingConfig, scalars
from skysep.jobs.train import train
from skysep.training import TrainConfig

TIMING = ["wall_s", "env_steps_per_s", "updates_per_s"]
RUN = """
algo = "dgn"
steps = 192
agents = 3
num_envs = 8
pool_size = 40
eval_scenarios = 8
log_every = 64
eval_every = 128
checkpoint_every = 64
seed = 3

[agent]
encoder = [16, 16]
heads = 2
head_dim = 4
learning_starts = 32
batch_size = 16

[env]
w_heading = 0.25

[run]
checkpoint_every_s = 0
"""


def _train(*args):
    res = CliRunner().invoke(main, ["train", *map(str, args), "--no-progress"])
    return res


def _metrics(run):
    return pd.read_csv(run / "metrics.csv").drop(columns=TIMING)


def test_a_run_folders_run_toml_runs_the_same_run_and_command_line_options_win(tmp_path):
    (tmp_path / "run.toml").write_text(RUN)
    res = _train("dgn", "--config", tmp_path / "run.toml", "--out", tmp_path / "a")
    assert res.exit_code == 0, res.output
    resolved = tomllib.loads((tmp_path / "a" / "run.toml").read_text())
    assert resolved["seed"] == 3 and resolved["env"] == {"w_heading": 0.25} and resolved["agent"]["heads"] == 2
    assert resolved["run"] == {"engine": "local", "checkpoint_every_s": 0.0}
    again = _train("dgn", "--config", tmp_path / "a" / "run.toml", "--out", tmp_path / "b")
    assert again.exit_code == 0, again.output
    pd.testing.assert_frame_equal(_metrics(tmp_path / "a"), _metrics(tmp_path / "b"))
    # the file's [env] reached the env: the same run with the default weight differs
    other = _train("dgn", "--config", tmp_path / "run.toml", "--out", tmp_path / "c", "--seed", 4)
    assert other.exit_code == 0, other.output
    assert tomllib.loads((tmp_path / "c" / "run.toml").read_text())["seed"] == 4
    assert not _metrics(tmp_path / "a").equals(_metrics(tmp_path / "c"))
    cfg_a = TrainConfig(**read_run_toml(tmp_path / "a" / "run.toml")["train"])
    assert cfg_a.env_overrides == {"w_heading": 0.25} and cfg_a.steps == 192


@pytest.mark.parametrize(
    "text, message",
    [
        ('algo = "dgn"\nstep = 5\n', "unknown key(s) 'step' (did you mean 'steps'?)"),
        ('algo = "dgn"\nsteps = "many"\n', "steps must be an integer >= 1, got 'many'"),
        ('algo = "dgn\n', "not valid TOML"),
        ('algo = "maddpg"\n', "algo = 'maddpg', but the command trains 'dgn'"),
        ("env = 3\n", "[env] must be a table"),
        ("[run]\nengines = 'ray'\n", "unknown key(s) 'engines' (did you mean 'engine'?)"),
        ("[run]\nengine = 'cloud'\n", "engine must be local, process or ray"),
        ("[logging]\nbackends = ['neptune']\n", "unknown backend(s) ['neptune']"),
        ("[logging]\nbackends = ['wandb']\n", "--log wandb needs the wandb package"),
        ("scenarios = 'here'\n", "scenarios must be a list of folder paths"),
        ("[env]\nw_headng = 0.2\n", "'w_headng' is not an option of the uav_compound env"),
        ("[env]\nw_heading = 'x'\n", "env options {'w_heading': 'x'}: UavCompoundConfig.w_heading must be a finite"),
        ("[agent]\nheads = 'many'\n", "DgnConfig.heads must be an integer >= 1, got 'many'"),
    ],
)
def test_a_wrong_run_file_is_one_line_naming_the_file(tmp_path, text, message, monkeypatch):
    monkeypatch.delitem(sys.modules, "wandb", raising=False)
    path = tmp_path / "bad.toml"
    path.write_text(text)
    res = _train("dgn", "--config", path, "--out", tmp_path / "run")
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.output.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1 and message in lines[0] and ("bad.toml" in lines[0] or "--log" in lines[0]), res.output
    assert not (tmp_path / "run").exists()


def test_unreadable_and_missing_run_files(tmp_path):
    with pytest.raises(InputError, match="cannot read"):
        read_run_toml(tmp_path / "none.toml")
    (tmp_path / "bin.toml").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(InputError, match="not a UTF-8 text file"):
        read_run_toml(tmp_path / "bin.toml")


def _tiny(**kw):
    return TrainConfig(**{**read_run_toml_text(RUN)["train"], **kw})


def read_run_toml_text(text: str) -> dict:
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "r.toml"
        p.write_text(text)
        return read_run_toml(p)


def test_tensorboard_gets_every_metrics_row_at_its_env_step(tmp_path):
    pytest.importorskip("tensorboard")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    train(_tiny(), tmp_path / "run", progress=False, logging=LoggingConfig(backends=("tensorboard",)))
    metrics = pd.read_csv(tmp_path / "run" / "metrics.csv")
    acc = EventAccumulator(str(tmp_path / "run" / "tensorboard"))
    acc.Reload()
    assert "return" in acc.Tags()["scalars"] and "segment" not in acc.Tags()["scalars"]
    for tag in ("return", "los", "eval_los"):
        events = acc.Scalars(tag)
        want = metrics.dropna(subset=[tag])
        assert [e.step for e in events] == want["env_steps"].tolist()
        assert [e.value for e in events] == pytest.approx(want[tag].tolist(), rel=1e-6)


def _standin(name: str, calls: list) -> types.ModuleType:
    """A module with W&B's or MLflow's call signatures that records what skysep calls."""
    mod = types.ModuleType(name)
    mod.__spec__ = importlib.machinery.ModuleSpec(name, None)
    if name == "wandb":

        class Run:
            def log(self, values, step=None):
                calls.append(("log", step, dict(values)))

            def finish(self):
                calls.append(("finish",))

        def init(project=None, name=None, dir=None, config=None):
            calls.append(("init", project, name, sorted(config)))
            return Run()

        mod.init = init
    else:
        mod.set_tracking_uri = lambda uri: calls.append(("uri", uri))
        mod.set_experiment = lambda name: calls.append(("experiment", name))
        mod.start_run = lambda run_name=None: calls.append(("start", run_name)) or object()
        mod.log_params = lambda params: calls.append(("params", sorted(params)))
        mod.log_metrics = lambda values, step=None: calls.append(("log", step, dict(values)))
        mod.end_run = lambda: calls.append(("finish",))
    return mod


@pytest.mark.parametrize("backend", ["wandb", "mlflow"])
def test_wandb_and_mlflow_get_the_same_rows_and_the_runs_configuration(tmp_path, monkeypatch, backend):
    calls: list = []
    monkeypatch.setitem(sys.modules, backend, _standin(backend, calls))
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    cfg = LoggingConfig(backends=(backend,), project="sep", run_name="r1")
    train(_tiny(), tmp_path / "run", progress=False, logging=cfg)
    metrics = pd.read_csv(tmp_path / "run" / "metrics.csv")
    logged = [c for c in calls if c[0] == "log"]
    assert [c[1] for c in logged] == metrics["env_steps"].tolist()
    for (_, _, values), (_, row) in zip(logged, metrics.iterrows(), strict=True):
        assert values == scalars({k: v for k, v in row.items() if pd.notna(v)})
    assert calls[-1] == ("finish",)
    if backend == "wandb":
        assert calls[0] == ("init", "sep", "r1", ["agent", "env", "init_from", "train"])
    else:
        assert calls[0][0] == "uri" and calls[0][1].endswith("/run/mlruns")
        assert ("experiment", "sep") in calls and ("start", "r1") in calls
        assert "train.steps" in next(c[1] for c in calls if c[0] == "params")
