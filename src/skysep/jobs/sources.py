"""Where a job's trajectories come from: a file (CSV/Parquet, skysep's or the traffic library's
column names), a traffic-library sample (``sample:NAME``) or skysep's synthetic crossing routes."""

from __future__ import annotations

from skysep.traffic.trajectories import Samples, read_trajectories, samples_from_frame


def load_samples(source: str, seed: int = 0) -> Samples:
    """The validated samples of ``source``: a path, ``sample:<name>`` or ``synthetic`` (an hour of
    crossing-route traffic drawn with ``seed``). Rows dropped for missing values: ``Samples.dropped``."""
    if source == "synthetic":
        from skysep.scenarios.synthetic import crossing_routes

        return samples_from_frame(crossing_routes(seed=seed), "synthetic crossing routes")
    if source.startswith("sample:"):
        from dataclasses import replace

        from skysep.interop.traffic import load_sample

        df, dropped = load_sample(source.split(":", 1)[1])
        return replace(samples_from_frame(df, source), dropped=dropped)
    return read_trajectories(source)
