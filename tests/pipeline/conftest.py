"""Fixtures of the pipeline tests: `local_ray` (one local Ray shared by every in-process run)
is in tests/conftest.py, shared with the fault-injection suite."""
