"""The package namespace is its public face: the exceptions and the version, nothing borrowed."""

import importlib.metadata

import lqrdob_casadi


def test_the_namespace_exports_no_helpers_of_its_own_imports():
    assert not hasattr(lqrdob_casadi, "version") and not hasattr(lqrdob_casadi, "PackageNotFoundError")
    assert lqrdob_casadi.__version__ == importlib.metadata.version("lqrdob-casadi")
    assert all(hasattr(lqrdob_casadi, name) for name in lqrdob_casadi.__all__)
