"""The compiled LA* kernel; everything else about the package is in pyproject.toml.

The extension is optional: an install without a C compiler still succeeds and runs the
pure-Python search (``planner/_kernel/__init__.py`` says which one runs).
"""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "planner._kernel._lastar",
            sources=["planner/_kernel/_lastar.c"],
            extra_compile_args=["-O2"],
            optional=True,
        )
    ]
)
