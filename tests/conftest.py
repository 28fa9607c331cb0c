"""Shared test fixtures: where the reference files are.

``tests/fixtures/`` holds the small HTK reference files the tests need (see
its README).  ``../shared`` (beside the project root) holds the complete HTK
reference set and the walking corpus; tests that need them skip cleanly when
that folder is absent.
"""
from pathlib import Path

import pytest

from gaitkit.htk.hmmlist import read_hmm_list
from gaitkit.htk.label import find_labels, read_mlf
from gaitkit.htk.mmf import read_mmf

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = ROOT / "tests" / "fixtures"
SHARED = ROOT.parent / "shared"
SHARED_HTK = SHARED / "fixtures" / "htk"
BANDAI = SHARED / "data" / "bandai-walk"


@pytest.fixture(scope="session")
def fixtures_dir() -> Path:
    """``tests/fixtures`` (always present)."""
    return FIXTURES


@pytest.fixture(scope="session")
def shared_htk() -> Path:
    """``../shared/fixtures/htk``; skips the test when it is absent."""
    if not SHARED_HTK.is_dir():
        pytest.skip("../shared/fixtures/htk is not present")
    return SHARED_HTK


@pytest.fixture(scope="session")
def bandai_dir() -> Path:
    """``../shared/data/bandai-walk``; skips the test when it is absent."""
    if not BANDAI.is_dir():
        pytest.skip("../shared/data/bandai-walk is not present")
    return BANDAI

@pytest.fixture(scope="session")
def diag_chain(fixtures_dir):
    """The diagonal training chain's hmm0 and its 25 training takes, as
    ``(model_set, [(key, path, label names)...])``: HERest's E-step input."""
    train = fixtures_dir / "train"
    ms = read_mmf([train / "diag" / "hmm0" / "hmmdefs"],
                  hmm_list=read_hmm_list(train / "lists" / "models.list"))
    mlf = read_mlf(train / "labels" / "steps.mlf")
    entries = []
    for path in sorted((train / "param" / "USER_D_A").glob("*.htk")):
        names = [lab.name for lab in find_labels(str(path), mlfs=[mlf]).labels]
        entries.append((str(path), str(path), names))
    return ms, entries
