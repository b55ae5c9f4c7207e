"""Helpers of the test suite: toy tasks and CLI, the workspace of recorded runs, the
catalogue of bad inputs, the kill harness and the worker scripts that tests start."""
