from __future__ import annotations

import pytest

import learnheur


@pytest.fixture
def grid():
    return learnheur.make("GridWorld-v0")
