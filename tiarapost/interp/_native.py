"""The joint mode's C kernels (docs/native.md), imported with a message that says what to do when
they were never built (a source checkout used without installing it)."""
from __future__ import annotations

try:
    from . import _ceval, _cplan
except ImportError as exc:                  # pragma: no cover - a broken or unbuilt checkout
    raise ImportError(
        f"tiarapost's C kernels are not built ({exc}): install the package with "
        "'python -m pip install .' (a C compiler is needed), or in a checkout run "
        "'python setup.py build_ext --inplace' (docs/native.md)") from exc

#: ``_ceval.cubics``: uniform sampling of cubic phases (the joint mode's timeline)
cubics = _ceval.cubics
__all__ = ["_ceval", "_cplan", "cubics"]
