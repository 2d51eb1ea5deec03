"""Shared test fixtures.  Tests read real data from ../shared in place; a missing
file there is a failure, never a skip."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from datapaths import MODEL_ARCHIVE, ROOT, SHARED, shared_path  # noqa: F401  (re-exported)


@pytest.fixture(scope="session")
def shared() -> Path:
    return shared_path()


@pytest.fixture(scope="session")
def model_path() -> Path:
    """The compiled model the tests use: $FACEEDIT_MODEL or the user's installed one;
    compiled from ../shared/models/ict-facekit.tar.xz when it is not there yet."""
    from faceedit.model.ict import read_ict
    from faceedit.model.store import save_model
    from faceedit.paths import compiled_model_path

    path = compiled_model_path()
    if not path.exists():
        save_model(read_ict(shared_path("models", "ict-facekit.tar.xz")), path)
    return path


@pytest.fixture(scope="session")
def model(model_path):
    from faceedit.model import load_model

    return load_model(model_path)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """With FACEEDIT_NO_SKIP=1 (set by `make test` and CI) a skipped test is a failure:
    missing data, packages or a display must never pass silently."""
    outcome = yield
    report = outcome.get_result()
    if os.environ.get("FACEEDIT_NO_SKIP") == "1" and report.skipped and not hasattr(report, "wasxfail"):
        report.outcome = "failed"
        reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else report.longrepr
        report.longrepr = f"skipped, which FACEEDIT_NO_SKIP=1 turns into a failure: {reason}"
