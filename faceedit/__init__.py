"""FaceEdit: fit a 3D face model to one photo, then edit expression and pose.

The engine (``faceedit.io``, ``faceedit.model``, ``faceedit.landmarks``,
``faceedit.fit``, ...) is plain numpy and never imports Qt; the editor lives in
``faceedit.gui`` and the command line in ``faceedit.cli``.
"""

__version__ = "0.1.0"
