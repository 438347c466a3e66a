import numpy as np
import pytest

from opengraspgen.labels.kappa import KappaError, kappa_from_translations


def test_kappa_golden_value():
    # object 1: extents (0.2, 0.4, 0.6) -> mean 0.4; object 2: extents 0.2 each -> 0.2
    a = np.array([[0, 0, 0], [0.2, 0.4, 0.6]])
    b = np.array([[1, 1, 1], [1.2, 1.2, 1.2], [1.1, 1.0, 1.05]])
    assert kappa_from_translations([a, b]) == pytest.approx(1 / 0.3)


def test_kappa_shift_invariant_and_errors():
    rng = np.random.default_rng(0)
    t = rng.normal(size=(100, 3)) * 0.05
    assert kappa_from_translations([t]) == pytest.approx(kappa_from_translations([t + 3.0]))
    with pytest.raises(KappaError):
        kappa_from_translations([])
    with pytest.raises(KappaError):
        kappa_from_translations([np.zeros((5, 3))])
