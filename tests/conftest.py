import os

from hypothesis import HealthCheck, settings

settings.register_profile(
    "skysep", deadline=None, max_examples=int(os.environ.get("SKYSEP_HYPOTHESIS_EXAMPLES", "150")),
    suppress_health_check=[HealthCheck.too_slow], derandomize=True,
)
settings.load_profile("skysep")
