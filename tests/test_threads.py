"""The parallel kernels (the pruned detection sweep and the env's fused decision kernel) give the
same numbers on one thread and on two. `python3 dev.py test` runs the suite on two single-threaded
xdist workers, so this test runs both kernels on two threads itself, in fresh processes."""

import hashlib
import os
import subprocess
import sys
import textwrap

import pytest

SCRIPT = textwrap.dedent("""
    import hashlib, numba, numpy as np
    from skysep import SeparationMinima, detect
    from skysep.scenarios.synthetic import random_box
    from skysep.envs.uav_compound import UavCompoundConfig, UavCompoundVec
    h = hashlib.sha256()
    s = random_box(4000, width_nm=150.0, seed=3)
    for method in ("pruned", "brute"):
        c = detect(s, SeparationMinima.enroute(), method=method)
        o = np.lexsort((c.j, c.i))
        for a in (c.i, c.j, c.tcpa, c.dcpa, c.t_in):
            h.update(np.ascontiguousarray(np.asarray(a)[o]).tobytes())
    vec = UavCompoundVec(256, UavCompoundConfig(agents=5, pool_size=64))
    obs, _ = vec.reset(1)
    rng = np.random.default_rng(0)
    for _ in range(12):
        obs, rew, term, trunc, info = vec.step(rng.integers(0, 3, (256, 5)))
        for a in (obs, rew, info["los_s"], info["min_dist_m"], info["adjacency"]):
            h.update(np.ascontiguousarray(a).tobytes())
    print(numba.get_num_threads(), h.hexdigest())
""")


@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="needs two cores for two numba threads")
def test_parallel_kernels_give_the_same_numbers_on_one_and_two_threads():
    out = {}
    for threads in ("1", "2"):
        env = {**os.environ, "NUMBA_NUM_THREADS": threads, "OMP_NUM_THREADS": "1"}
        r = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, r.stderr[-3000:]
        n, digest = r.stdout.split()
        assert n == threads
        out[threads] = digest
    assert out["1"] == out["2"]
    assert len(out["1"]) == len(hashlib.sha256().hexdigest())
