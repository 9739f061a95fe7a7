"""nlverify: analysis and verification of nonlinear feedback systems.

``nlverify.check``, ``certify``, ``simulate``, ``results``, ``result`` and ``query`` are the
Python API (:mod:`nlverify.api`, docs/python-api.md), imported on first use so that
``import nlverify`` (and with it every command's start) stays cheap.
"""

from __future__ import annotations

import sys
import types
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the API's signatures, for type checkers and editors
    from nlverify.api import (
        Run,
        Simulation,
        certify,
        check,
        query,
        result,
        results,
        simulate,
    )

__version__ = "0.1.0"

__all__ = ["Run", "Simulation", "certify", "check", "query", "result", "results", "simulate"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from nlverify import api

        return getattr(api, name)
    raise AttributeError(f"module 'nlverify' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *__all__])


class _CertifyPackage(types.ModuleType):
    """The subpackage nlverify.certify, callable as the API's :func:`nlverify.api.certify`:
    importing a subpackage binds its name on the package, over the function's."""

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        from nlverify import api

        return api.certify(*args, **kwargs)


class _Package(types.ModuleType):
    def __setattr__(self, name: str, value: Any) -> None:
        if name == "certify" and type(value) is types.ModuleType:
            value.__class__ = _CertifyPackage
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
