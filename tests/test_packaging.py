"""The desktop entry and the AppStream metadata validate with the distributions' own tools, and
point at an icon and a screenshot the repository has."""

from __future__ import annotations

import configparser
import shutil
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
APP_ID = "io.github.faceedit.FaceEdit"
DESKTOP = ROOT / "packaging" / f"{APP_ID}.desktop"
METAINFO = ROOT / "packaging" / f"{APP_ID}.metainfo.xml"


def _tool(name: str, package: str) -> str:
    path = shutil.which(name)
    if path is None:
        pytest.skip(f"{name} is not installed: apt-get install {package}")
    return path


def test_desktop_entry_validates_and_names_the_shipped_icon():
    run = subprocess.run([_tool("desktop-file-validate", "desktop-file-utils"), str(DESKTOP)],
                         capture_output=True, text=True)
    assert run.returncode == 0 and "error" not in run.stdout.lower(), run.stdout + run.stderr
    entry = configparser.ConfigParser(interpolation=None)
    entry.read(DESKTOP)
    icon = entry["Desktop Entry"]["Icon"]
    svg = ROOT / "resources" / f"{icon}.svg"
    assert ET.parse(svg).getroot().tag.endswith("svg")
    assert entry["Desktop Entry"]["Exec"].split()[0] == "faceedit"


def test_appstream_metadata_validates():
    run = subprocess.run([_tool("appstreamcli", "appstream"), "validate", "--no-net", str(METAINFO)],
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stdout + run.stderr
    root = ET.parse(METAINFO).getroot()
    assert root.findtext("id") == APP_ID
    assert root.findtext("launchable") == DESKTOP.name
    shot = root.find("screenshots/screenshot/image").text
    assert (ROOT / "docs" / Path(shot).name).is_file()  # the published URL is the repository's docs/screenshot.png
