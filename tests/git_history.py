"""Reading files as the git history holds them, for tests of docs that quote an overwritten
result or an earlier benchmark output. No tests here."""

import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def git(*args: str) -> str:
    """The output of ``git ARGS`` run at the repository root; the calling test skips where the
    clone cannot answer (a shallow clone, a missing revision, no git)."""
    try:
        return subprocess.run(["git", *args], cwd=REPO, check=True, capture_output=True, text=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip(f"`git {' '.join(args)}`: not in this clone's history")


def git_show(spec: str) -> str:
    """A file as committed, ``git show COMMIT:PATH`` from the repository root.

    Parameters
    ----------
    spec : str
        ``COMMIT:PATH`` (any revision git accepts, e.g. ``abc1234^:experiments/results/ROW.json``).

    Returns
    -------
    str
        The file's text at that revision; the calling test skips where the clone lacks that
        history (a shallow clone, no git).
    """
    return git("show", spec)
