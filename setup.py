"""Packaging beyond pyproject.toml: the repository's top-level folders robots/ (the robot cells) and
parts/ (the embedded part files) install inside the package as ``workbench/robots`` and
``workbench/parts``, every file under them (cell files, URDFs, meshes, NOTICE, LICENSE), so
:mod:`workbench.resources` finds them through importlib.resources in a wheel, an sdist or an
editable install alike. Everything else is in pyproject.toml."""

from setuptools import find_packages, setup

DATA = {"workbench.robots": "robots", "workbench.parts": "parts"}

setup(
    packages=find_packages(include=["workbench", "workbench.*"]) + list(DATA),
    package_dir=DATA,
    package_data={"workbench": ["py.typed"], **{package: ["**/*"] for package in DATA}},
    exclude_package_data={package: ["**/__pycache__/*", "**/*.pyc"] for package in DATA},
)
