"""Fitting the face model to 68 landmarks of one photo (Hong et al., Sensors 2020).

Public API (docs/CONTRACTS.md, faceedit.fit): :class:`Pose`, :func:`project`, :func:`fit_face`,
:class:`FitResult`, :class:`ContourRound`, :class:`FitOptions`.
"""

from faceedit.fit.camera import Pose, angles_from_rotation, initial_pose, project, rotation_from_angles
from faceedit.fit.result import METHODS, ContourRound, FitResult
from faceedit.fit.solver import FitOptions, fit_face, prepare

__all__ = [
    "METHODS",
    "ContourRound",
    "FitOptions",
    "FitResult",
    "Pose",
    "angles_from_rotation",
    "fit_face",
    "initial_pose",
    "prepare",
    "project",
    "rotation_from_angles",
]
