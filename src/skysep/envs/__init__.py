"""Conflict-resolution environments (report §5, §7): one batched core, PettingZoo faces."""
