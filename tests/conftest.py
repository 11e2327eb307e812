import os

import pytest
from hypothesis import HealthCheck, settings

settings.register_profile(
    "skysep",
    deadline=None,
    max_examples=int(os.environ.get("SKYSEP_HYPOTHESIS_EXAMPLES", "150")),
    suppress_health_check=[HealthCheck.too_slow],
    derandomize=os.environ.get("SKYSEP_HYPOTHESIS_RANDOM") != "1",
    database=None,
)
settings.load_profile("skysep")


@pytest.fixture
def ascii_locale_python():
    """Run ``code`` (with ``args`` as sys.argv[1:]) in a Python whose locale encoding is ASCII (the
    C locale without UTF-8 mode or locale coercion: what a file opened without an encoding would be
    read in on such a machine), importing skysep from this test's sys.path; returns its stdout, the
    test failing with its stderr when it fails. The locale's encoding is checked first."""
    import subprocess
    import sys

    env = {
        **os.environ,
        "LC_ALL": "C",
        "LANG": "C",
        "PYTHONUTF8": "0",
        "PYTHONCOERCECLOCALE": "0",
        "PYTHONPATH": os.pathsep.join(p for p in sys.path if p),
    }
    check = "import codecs, locale; assert codecs.lookup(locale.getpreferredencoding(False)).name == 'ascii'\n"

    def run(code: str, *args: str) -> str:
        out = subprocess.run(
            [sys.executable, "-c", check + code, *args], env=env, capture_output=True, text=True, encoding="utf-8"
        )
        assert out.returncode == 0, out.stderr
        return out.stdout

    return run
