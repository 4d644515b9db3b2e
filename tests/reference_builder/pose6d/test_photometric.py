"""The no-depth fit's photometric cue: the correlation of log grey levels between the image and
the template's render, against values worked out from the image model (colour = albedo x shading)."""

import numpy as np
import pytest

from reference_builder.pose6d.estimator import log_grey_correlation


def _grey(values: np.ndarray) -> np.ndarray:
    return np.repeat(np.asarray(values, np.float64)[:, None], 3, axis=1)


def test_the_same_image_under_another_exposure_correlates_fully():
    rng = np.random.default_rng(0)
    image = rng.uniform(60.0, 200.0, size=2000)
    # log1p(k x) = log(k) + log(x) + O(1/x): a gain is an offset of the logs
    assert log_grey_correlation(_grey(image), _grey(0.5 * image)) == pytest.approx(1.0, abs=2e-3)


def test_a_different_texture_shares_only_the_shading():
    # two faces lit 1.0 and 0.5 (log shading +-ln(2)/2 about its mean, variance ln(2)^2 / 4), each
    # pixel's albedo log-uniform over a factor e (variance 1/12): the render with a plain texture
    # is the shading alone, so the correlation is sqrt(var_s / (var_s + var_a))
    rng = np.random.default_rng(1)
    n = 20000
    shading = np.where(np.arange(n) % 2 == 0, 1.0, 0.5)
    albedo = np.exp(rng.uniform(0.0, 1.0, size=n))
    observed = 60.0 * albedo * shading
    rendered = 200.0 * shading
    var_s, var_a = np.log(2.0) ** 2 / 4.0, 1.0 / 12.0
    assert log_grey_correlation(_grey(observed), _grey(rendered)) == pytest.approx(np.sqrt(var_s / (var_s + var_a)), abs=0.02)


def test_unrelated_or_flat_pixels_give_no_evidence():
    rng = np.random.default_rng(2)
    a, b = rng.uniform(20.0, 240.0, size=(2, 4000))
    assert abs(log_grey_correlation(_grey(a), _grey(b))) < 0.1  # 1/sqrt(4000) = 0.016 expected spread
    assert log_grey_correlation(_grey(a), _grey(np.full(4000, 128.0))) == 0.0
    assert log_grey_correlation(_grey(a[:5]), _grey(b[:5])) == 0.0  # too few pixels
