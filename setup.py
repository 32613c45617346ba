"""Builds the optional C filter bank (mavid/identify/_svfkernel.c); metadata is in pyproject."""

from setuptools import Extension, setup

setup(ext_modules=[Extension("mavid.identify._svfkernel", ["mavid/identify/_svfkernel.c"],
                             extra_compile_args=["-O3", "-std=c99"], optional=True)])
