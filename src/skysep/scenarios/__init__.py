"""Scenario generation: synthetic traffic, CRECONF, the report's Algorithms 1 and 2, files."""
