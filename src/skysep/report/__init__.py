"""Plots and HTML pages from tables; nothing here computes results of its own."""
