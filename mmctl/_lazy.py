"""Packages whose public names are imported on first use (layer 0: imports nothing of mmctl).

``mmctl.models`` and ``mmctl.campaign`` re-export names from their submodules, and those
submodules load Pinocchio, yourdfpy/trimesh, Dask and pandas: seconds of imports. A
package that imports them at its top makes ``import mmctl.models.table2`` (and with it
``mmctl --help``) pay all of that. :func:`lazy_exports` gives such a package the
module-level ``__getattr__`` and ``__dir__`` of PEP 562 instead: ``from mmctl.models
import Formation`` imports ``mmctl.models.formation`` then, and only then.
"""
from __future__ import annotations

import importlib

__all__ = ["lazy_exports"]


def lazy_exports(package: str, where: dict[str, str]):
    """(``__getattr__``, ``__dir__``) for ``package`` whose public name ``n`` lives in
    its submodule ``where[n]``; a name is imported once and then kept in the package."""
    namespace = importlib.import_module(package).__dict__

    def __getattr__(name: str):
        mod = where.get(name)
        if mod is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{package}.{mod}"), name)
        namespace[name] = value
        return value

    def __dir__():
        return sorted(set(namespace) | set(where))

    return __getattr__, __dir__
