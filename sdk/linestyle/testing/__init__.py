"""Helpers for tests and examples: analytic shapes and small synthetic USD stages (no test framework)."""
