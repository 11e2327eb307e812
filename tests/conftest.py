import os

from hypothesis import HealthCheck, settings

settings.register_profile(
    "skysep", deadline=None, max_examples=int(os.environ.get("SKYSEP_HYPOTHESIS_EXAMPLES", "150")),
    suppress_health_check=[HealthCheck.too_slow], derandomize=os.environ.get("SKYSEP_HYPOTHESIS_RANDOM") != "1", database=None,
)
settings.load_profile("skysep")
