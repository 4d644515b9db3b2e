"""Callables used as ``module:function`` policies by the tests."""

import numpy as np


def zeros(obs):
    return np.zeros(69, dtype=np.float32)
