"""The compiled modules; all else is in pyproject.toml.

Built at install (Cython, then a C compiler with Python's headers): the planner's local search
(docs/planner.md says why it is not Python) and the decision path's stage terms and look-ahead
(docs/learning.md).
"""

from setuptools import Extension, setup

setup(ext_modules=[
    Extension("swarmctl.planner.ils", ["swarmctl/planner/ils.pyx"]),
    Extension("policies.stage_kernel", ["policies/stage_kernel.pyx"]),
])
