"""Benchmarks and their tools; the product never imports this package."""
