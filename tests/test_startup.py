"""What a command costs before it does any work (issue 27): ``import skysep`` and the CLI's own
module load no numerical library, so ``skysep --help`` starts at once; the public names still
load on first use; and the OpenMP threads of the numba kernels sleep instead of spinning between
parallel regions unless the user chose otherwise. Each in a fresh interpreter."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

HEAVY = ("numpy", "numba", "pandas", "torch", "matplotlib", "scipy", "pyarrow")


def _python(code: str, **env: str) -> str:
    full = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"} | env
    res = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], env=full, capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    return res.stdout.strip()


def test_importing_the_package_and_the_cli_loads_no_numerical_library():
    out = _python(
        f"""
        import sys
        import skysep, skysep.cli
        print(sorted(m for m in {HEAVY!r} if m in sys.modules))
        """
    )
    assert out == "[]"


def test_the_public_names_load_on_first_use():
    out = _python(
        """
        import sys
        import skysep
        assert "skysep.conflicts.detection" not in sys.modules
        from skysep import Conflicts, SeparationMinima, TrafficState, detect
        import skysep.conflicts.detection as d, skysep.traffic.state as t
        assert detect is d.detect and Conflicts is d.Conflicts and TrafficState is t.TrafficState
        assert skysep.detect is detect and {"detect", "TrafficState", "__version__"} <= set(dir(skysep))
        try:
            skysep.no_such_name
        except AttributeError as exc:
            print(exc)
        """
    )
    assert out == "module 'skysep' has no attribute 'no_such_name'"


def test_openmp_threads_sleep_between_kernels_unless_the_user_chose():
    code = """
        import os
        import skysep.conflicts.detection as d
        d.warm_up()  # a parallel kernel has run: the policy was read by then
        print(os.environ.get("OMP_WAIT_POLICY"))
        """
    assert _python(code) == "PASSIVE"
    assert _python(code, OMP_WAIT_POLICY="ACTIVE") == "ACTIVE"


def test_help_runs_from_the_console_script():
    exe = os.path.join(os.path.dirname(sys.executable), "skysep")
    res = subprocess.run([exe, "--help"], capture_output=True, text=True)
    assert res.returncode == 0 and "Usage: skysep" in res.stdout and "detect" in res.stdout
