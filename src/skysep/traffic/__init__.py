"""The traffic state and how it moves."""
