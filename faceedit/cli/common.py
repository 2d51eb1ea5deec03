"""What several subcommands share: the IMAGE argument (a photo file, or ``demo``)."""

from __future__ import annotations

from pathlib import Path

from faceedit.demo import DEMO_NAME, resolve_image

#: how every command's help describes an IMAGE argument
IMAGE_HELP = (f"photo file (JPEG, PNG, TIFF...), or `{DEMO_NAME}` for the built-in demo photo "
              f"(write ./{DEMO_NAME} for a file of that name)")


def image_path(value: str | None) -> Path | None:
    """The file an IMAGE argument names: ``demo`` -> the demo photo (written on first use),
    anything else -> that path (``~`` expanded); None stays None.  The one resolver every
    command uses, so ``demo`` works wherever an IMAGE is accepted."""
    return None if value is None else resolve_image(value)
