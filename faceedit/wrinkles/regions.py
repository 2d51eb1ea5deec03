"""The five wrinkle regions (Hong et al. 2020, Sec. 2.2.1), defined once in the model's UV space."""

from __future__ import annotations

REGIONS = ("eye_corner_left", "eye_corner_right", "glabella", "nasolabial_left", "nasolabial_right")
