"""Replay buffer: a ring of numpy arrays, one per field, sampled uniformly with its own seeded
generator. Its whole content and the generator's state go into a checkpoint, so a resumed run
samples exactly what the uninterrupted one would have."""

from __future__ import annotations

import numpy as np

from skysep.resources import check_memory


class ReplayBuffer:
    """``capacity`` transitions of the fields in ``spec`` (name -> (shape, dtype))."""

    def __init__(self, capacity: int, spec: dict[str, tuple[tuple[int, ...], str]], seed: int = 0):
        if capacity < 1:
            raise ValueError(f"ReplayBuffer: capacity must be >= 1, got {capacity}")
        self.capacity = int(capacity)
        self.spec = {k: (tuple(shape), np.dtype(dt)) for k, (shape, dt) in spec.items()}
        per = sum(int(np.prod(shape, dtype=np.int64)) * dt.itemsize for shape, dt in self.spec.values())
        check_memory(
            f"a replay buffer of {self.capacity:,} transitions ({per:,} B each)",
            per * self.capacity,
            "a smaller buffer_size, or fewer agents",
        )
        self.data = {k: np.zeros((self.capacity, *shape), dt) for k, (shape, dt) in self.spec.items()}
        self.pos = 0
        self.size = 0
        self.rng = np.random.default_rng(seed)

    def __len__(self) -> int:
        return self.size

    def add(self, **batch: np.ndarray) -> None:
        """Append a batch of transitions (every field, same leading length); the oldest are overwritten."""
        if set(batch) != set(self.spec):
            raise ValueError(f"ReplayBuffer.add: fields {sorted(batch)} != {sorted(self.spec)}")
        n = len(next(iter(batch.values())))
        idx = (self.pos + np.arange(n)) % self.capacity
        for k, v in batch.items():
            self.data[k][idx] = v
        self.pos = int((self.pos + n) % self.capacity)
        self.size = int(min(self.capacity, self.size + n))

    def sample(self, n: int) -> dict[str, np.ndarray]:
        """``n`` transitions drawn uniformly with replacement."""
        idx = self.rng.integers(0, self.size, n)
        return {k: v[idx] for k, v in self.data.items()}

    # -- checkpoint -----------------------------------------------------------------------------
    def state_dict(self) -> tuple[dict[str, np.ndarray], dict]:
        """(arrays of the filled part, JSON-able metadata including the generator state)."""
        arrays = {k: v[: self.size] for k, v in self.data.items()}
        return arrays, {
            "pos": self.pos,
            "size": self.size,
            "capacity": self.capacity,
            "rng": self.rng.bit_generator.state,
        }

    def load_state_dict(self, arrays: dict[str, np.ndarray], meta: dict) -> None:
        if meta["capacity"] != self.capacity:
            raise ValueError(f"replay buffer capacity {meta['capacity']} in the checkpoint, {self.capacity} configured")
        size = int(meta["size"])
        for k, (shape, dt) in self.spec.items():
            a = np.asarray(arrays[k])
            if a.shape != (size, *shape):
                raise ValueError(f"replay field {k!r}: shape {a.shape} in the checkpoint, expected {(size, *shape)}")
            self.data[k][:size] = a.astype(dt, copy=False)
        self.size, self.pos = size, int(meta["pos"])
        self.rng.bit_generator.state = meta["rng"]
