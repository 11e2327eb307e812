"""Conflict detection: separation minima, state-based CPA detection, compound conflicts."""
