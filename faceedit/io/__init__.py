"""Reading and writing files: images (:mod:`faceedit.io.images`) and landmark files
(:mod:`faceedit.io.landmark_files`)."""

from faceedit.io.images import LoadedImage, load_image, save_image
from faceedit.io.landmark_files import read_landmarks, write_landmarks

__all__ = ["LoadedImage", "load_image", "save_image", "read_landmarks", "write_landmarks"]
