"""The Python API: the package's own names reach their subpackages, and every public function
and class of every subpackage says what it does."""

import importlib
import inspect

import pytest

import neuroanimator

PACKAGES = ("physics", "data", "emulator", "train", "emulate", "control", "bench", "render", "envs", "export", "gltf")


def test_the_package_names_reach_their_subpackages():
    for name, package in neuroanimator.API.items():
        assert getattr(neuroanimator, name) is getattr(importlib.import_module(f"neuroanimator.{package}"), name)
        assert name in dir(neuroanimator)
    with pytest.raises(AttributeError, match="no attribute 'nonesuch'"):
        neuroanimator.nonesuch  # noqa: B018


def test_every_public_function_and_class_has_a_docstring():
    missing = []
    for package in PACKAGES:
        module = importlib.import_module(f"neuroanimator.{package}")
        for name in dir(module):
            obj = getattr(module, name)
            if name.startswith("_") or not (inspect.isfunction(obj) or inspect.isclass(obj)):
                continue
            if not (obj.__doc__ or "").strip():
                missing.append(f"neuroanimator.{package}.{name}")
    assert not missing, missing
