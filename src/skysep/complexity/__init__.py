"""Airspace complexity: the interdependency graph of the traffic and its indicators over time (report §7)."""
