"""Typed errors.  Every message is written for the person using FaceEdit:
it says what went wrong and, where possible, what to do about it."""


def one_line(text: object, limit: int = 200) -> str:
    """``text`` on one line, cut to ``limit`` characters: for quoting a library's reason (zip errors
    can quote raw header bytes) inside a message."""
    line = " ".join(str(text).split())
    return line if len(line) <= limit else line[:limit] + "..."


class FaceEditError(Exception):
    """Base class of every error FaceEdit reports to a user."""


class ImageError(FaceEditError):
    """A file could not be read as an image (missing, not an image, corrupt, too small)."""


class NoFaceError(FaceEditError):
    """No face was found in an image."""


class LandmarkFileError(FaceEditError):
    """A landmark file is malformed or has the wrong number of points."""


class ModelError(FaceEditError):
    """A face model source or compiled model is missing, inconsistent or corrupt."""


class ModelNotInstalledError(ModelError):
    """No compiled face model is installed where FaceEdit looks for one."""


class FitError(FaceEditError):
    """A fit cannot succeed on the given input (e.g. degenerate landmarks)."""


class Cancelled(FaceEditError):
    """Long work was cancelled by the user (the ``should_cancel`` callback said so)."""


class FrontalizeError(FaceEditError):
    """A fit cannot be frontalized (another model's fit, another image's fit, a pose too far turned)."""


class BatchError(FaceEditError):
    """A batch cannot start: its source (folder or CSV manifest), output folder or operations are wrong."""


class ExpressionError(FaceEditError):
    """An expression preset or weight set is unknown, damaged or does not fit the face model; or a
    synthesis cannot run on the given photo and fit."""
