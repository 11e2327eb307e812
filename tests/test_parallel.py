"""The executor interface: local, process and Ray give the same results; Ray runs only inside a
loopback-only network namespace (it would otherwise bind the machine's own address)."""

import json
import textwrap

import pandas as pd
import pytest
from loopback import require_loopback_namespace, run_in_loopback

from skysep.errors import InputError
from skysep.parallel import executor, map_ordered


def _square_plus(x, y):
    return x * x + y


def test_engines_map_in_order_and_agree():
    items = [(k, 10 * k) for k in range(7)]
    want = [k * k + 10 * k for k in range(7)]
    for engine in ("local", "process"):
        ex = executor(engine, workers=2)
        try:
            assert map_ordered(ex, _square_plus, items) == want
        finally:
            ex.shutdown()
    with pytest.raises(InputError, match="one of local, process, ray"):
        executor("dask")


def test_local_error_surfaces_from_the_future():
    ex = executor("local")
    with pytest.raises(ZeroDivisionError):
        map_ordered(ex, lambda a: 1 / a, [(0,)])


def _evaluate(tmp_path, engine, name):
    from skysep.jobs.evaluate import evaluate
    from skysep.jobs.generate import generate_set

    src = tmp_path / "set"
    if not src.exists():
        generate_set("uav", src, count=300, agents=3, seed=4)  # two chunks of 256
    evaluate(["none", "random", "dgn-uav"], src, tmp_path / name, replays=0, engine=engine, workers=2)
    return pd.read_csv(tmp_path / name / "episodes.csv")


def test_evaluation_is_identical_on_local_and_process_engines(tmp_path):
    a = _evaluate(tmp_path, "local", "a")
    b = _evaluate(tmp_path, "process", "b")
    pd.testing.assert_frame_equal(a, b)
    assert len(a) == 3 * 300 * 3


def _set_files(folder):
    return {name: (folder / name).read_bytes() for name in ("scenarios.jsonl", "manifest.json", "geometry.csv")}


@pytest.mark.parametrize("kind,count", [("uav", 2100), ("enroute", 1100)])
def test_generate_is_identical_on_every_engine_and_chunked_by_count(tmp_path, kind, count):
    """Chunks of 1,000 scenarios from their own streams: local and process write the same bytes,
    ids are numbered across chunks, and a set's first chunk is the same whatever the count."""
    from skysep.jobs.generate import CHUNK, generate_set

    m = generate_set(kind, tmp_path / "a", count, 3, 7)
    generate_set(kind, tmp_path / "b", count, 3, 7, engine="process", workers=2)
    assert _set_files(tmp_path / "a") == _set_files(tmp_path / "b")
    lines = (tmp_path / "a" / "scenarios.jsonl").read_text().splitlines()
    ids = [json.loads(x)["id"] for x in lines]
    prefix = "enr" if kind == "enroute" else "uav"
    assert ids == [f"{prefix}-{k:05d}" if kind == "enroute" else f"{prefix}-{k:04d}" for k in range(1, count + 1)]
    assert m["version"] == 2 and m["chunk"] == CHUNK and m["count"] == count
    if kind == "enroute":  # each chunk makes its own bases, numbered on from the chunks before
        bases = {json.loads(x)["base"] for x in lines}
        assert len(bases) == -(-count // 10) and {"base-0000", "base-0100", "base-0109"} <= bases
        assert {json.loads(x)["params"]["count"] for x in lines} == {count}  # the set's parameters
    small = generate_set(kind, tmp_path / "c", CHUNK, 3, 7)
    first = (tmp_path / "c" / "scenarios.jsonl").read_text().splitlines()
    strip = lambda x: {k: v for k, v in json.loads(x).items() if k not in ("id", "params")}  # noqa: E731
    assert [strip(x) for x in first] == [strip(x) for x in lines[:CHUNK]]
    assert small["count"] == CHUNK


def _complexity_grid():
    from skysep.scenarios.synthetic import crossing_routes
    from skysep.traffic.trajectories import Filters, resample, samples_from_frame

    return resample(samples_from_frame(crossing_routes(seed=1)), 10.0, Filters())


def test_windowed_complexity_is_the_single_run_exactly():
    """Windows of whole steps cut no edge: graph, node and step indicators and communities are
    the single run's, bit for bit, for any window (1 step, 7, more than the period) and engine."""
    import numpy as np

    from skysep.complexity.communities import communities
    from skysep.complexity.timeseries import complexity_timeseries, windowed_complexity

    grid = _complexity_grid()
    one = complexity_timeseries(grid)
    comm = communities(grid, one.graph, one.nodes, range(0, grid.n_steps, 6), seed=3)
    assert len(comm) > 20 and one.graph.w.size > 1000
    for window, engine in ((1, "local"), (7, "local"), (50, "process"), (10**6, "local")):
        res, c = windowed_complexity(grid, window_steps=window, community_every=6, seed=3, engine=engine, workers=2)
        assert res.graph == one.graph, window
        for k in ("degree", "strength", "clustering", "nnd"):
            assert np.array_equal(getattr(res.nodes, k), getattr(one.nodes, k), equal_nan=True), (window, k)
        pd.testing.assert_frame_equal(res.sector, one.sector)
        pd.testing.assert_frame_equal(res.aircraft, one.aircraft)
        pd.testing.assert_frame_equal(c, comm)
    with pytest.raises(ValueError, match="window_steps must be an integer >= 1"):
        windowed_complexity(grid, window_steps=0)


def test_cli_complexity_same_files_on_local_and_process(tmp_path):
    from click.testing import CliRunner

    from skysep.cli import main

    for name, extra in (("a", []), ("b", ["--engine", "process", "--workers", "2", "--window-s", "600"])):
        r = CliRunner().invoke(
            main, ["complexity", "--out", str(tmp_path / name), "--communities-every-s", "300", *extra]
        )
        assert r.exit_code == 0, r.output
    for f in ("sector.csv", "summary.csv", "communities.csv"):
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes(), f
    pd.testing.assert_frame_equal(
        pd.read_parquet(tmp_path / "a" / "aircraft.parquet"), pd.read_parquet(tmp_path / "b" / "aircraft.parquet")
    )
    r = CliRunner().invoke(main, ["complexity", "--out", str(tmp_path / "c"), "--window-s", "0"])
    assert r.exit_code == 2 and "--window-s must be > 0" in r.output


TINY_TRAIN = dict(
    algo="dgn",
    steps=192,
    agents=3,
    num_envs=8,
    pool_size=60,
    eval_scenarios=12,
    log_every=96,
    eval_every=96,
    checkpoint_every=96,
    rollout_workers=2,
    rollout_steps=3,
    agent_overrides={"encoder": [16, 16], "heads": 2, "head_dim": 4, "learning_starts": 32, "batch_size": 16},
)

RAY_SCRIPT = textwrap.dedent("""
    import json, sys
    import pandas as pd
    from skysep.jobs.evaluate import evaluate
    from skysep.jobs.generate import generate_set
    out = sys.argv[1]
    evaluate(["none", "random", "dgn-uav"], out + "/set", out + "/by-ray", replays=0, engine="ray", workers=2)
    generate_set("uav", out + "/gen-ray", 1100, 3, 7, engine="ray", workers=2)
    from skysep.jobs.complexity import ComplexityConfig, run_complexity
    run_complexity(ComplexityConfig(out=out + "/cx-ray", window_s=600.0, communities_every_s=300.0), engine="ray", workers=2)
    from skysep.jobs.train import train
    from skysep.training import TrainConfig
    train(TrainConfig(**json.loads(sys.argv[2])), out + "/train-ray", progress=False, engine="ray")
    print(json.dumps({"rows": len(pd.read_csv(out + "/by-ray/episodes.csv"))}))
""")


def test_evaluation_on_ray_equals_local_in_a_loopback_namespace(tmp_path):
    pytest.importorskip("ray")
    require_loopback_namespace()
    local = _evaluate(tmp_path, "local", "a")
    home = tmp_path / "home"
    home.mkdir()
    r = run_in_loopback(RAY_SCRIPT, [str(tmp_path), json.dumps(TINY_TRAIN)], home)
    assert r.returncode == 0, r.stderr[-3000:]
    assert json.loads(r.stdout.strip().splitlines()[-1])["rows"] == len(local)
    pd.testing.assert_frame_equal(local, pd.read_csv(tmp_path / "by-ray" / "episodes.csv"))
    from skysep.jobs.generate import generate_set

    generate_set("uav", tmp_path / "gen-local", 1100, 3, 7)  # two chunks
    assert _set_files(tmp_path / "gen-local") == _set_files(tmp_path / "gen-ray")
    from skysep.jobs.complexity import ComplexityConfig, run_complexity

    run_complexity(ComplexityConfig(out=str(tmp_path / "cx-local"), communities_every_s=300.0))
    for f in ("sector.csv", "summary.csv", "communities.csv"):
        assert (tmp_path / "cx-local" / f).read_bytes() == (tmp_path / "cx-ray" / f).read_bytes(), f
    from skysep.jobs.train import train
    from skysep.training import TrainConfig

    train(TrainConfig(**TINY_TRAIN), tmp_path / "train-local", progress=False)
    noisy = ["wall_s", "env_steps_per_s", "updates_per_s"]
    pd.testing.assert_frame_equal(
        pd.read_csv(tmp_path / "train-local" / "metrics.csv").drop(columns=noisy),
        pd.read_csv(tmp_path / "train-ray" / "metrics.csv").drop(columns=noisy),
    )
