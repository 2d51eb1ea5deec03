"""Fitting the face model to 68 landmarks of one photo (Hong et al., Sensors 2020).

Public API (docs/CONTRACTS.md, faceedit.fit): :class:`Pose`, :func:`project`, :func:`fit_face`,
:class:`FitResult`, :class:`ContourRound`, :class:`FitOptions`.

The names are imported on first use (PEP 562), so ``faceedit.fit.result`` (e.g. ``METHODS`` for a
command line's choices) does not pull in the solver and SciPy's optimizers (~0.3 s at start-up).
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "Pose": "camera", "angles_from_rotation": "camera", "initial_pose": "camera", "project": "camera",
    "rotation_from_angles": "camera",
    "METHODS": "result", "ContourRound": "result", "FitResult": "result",
    "FitOptions": "solver", "fit_face": "solver", "prepare": "solver",
}
_SUBMODULES = ("_blas", "camera", "contour", "energy", "export", "kernels", "result", "solver", "synthetic")

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(f"faceedit.fit.{_EXPORTS[name]}"), name)
        globals()[name] = value
        return value
    if name in _SUBMODULES:
        return importlib.import_module(f"faceedit.fit.{name}")
    raise AttributeError(f"module 'faceedit.fit' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
