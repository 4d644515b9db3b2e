"""Callables used as ``module:function`` policies by the tests."""

import numpy as np

ACTIONS_FOR_OBS = {344: 69, 470: 111}
"""Action size of each env version's observation size (v0, v1)."""


def zeros(obs):
    return np.zeros(ACTIONS_FOR_OBS[len(obs)], dtype=np.float32)
