"""Evaluation: rollouts of any policy (learned, baseline) -> episode tables -> the report's metrics."""
