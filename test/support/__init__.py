"""Helpers shared by the test suite (the vcan environment)."""
