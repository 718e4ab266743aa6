"""Helpers a unit test file and its property test file share (tests/README.md).

Imported as ``helpers.<subject>``: tests/ is on sys.path through tests/conftest.py.
"""
