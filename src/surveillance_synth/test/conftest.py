"""Fixtures of the synthesis tests: the paper's 5x5 game (Figure 1)."""

from __future__ import annotations

import pytest

from surveillance_synth.model.game import SurveillanceGame, load_game
from synth_testlib import PAPER5X5, Cells


@pytest.fixture(scope="session")
def paper() -> SurveillanceGame:
    return load_game(PAPER5X5)


@pytest.fixture(scope="session")
def cells(paper: SurveillanceGame) -> Cells:
    return Cells(paper)
