"""The one compiled module, the planner's local search; all else is in pyproject.toml.

Built at install (Cython, then a C compiler with Python's headers): docs/planner.md says why
that search is not Python.
"""

from setuptools import Extension, setup

setup(ext_modules=[Extension("swarmctl.planner.ils", ["swarmctl/planner/ils.pyx"])])
