"""pytest configuration shared by the test suite and the doctests of the package
(``pytest --doctest-modules deburr_lab``, run by ``make test``)."""
import numpy as np
import pytest
from _pytest.doctest import DoctestItem


@pytest.fixture(autouse=True)
def _stable_numpy_printing(request, doctest_namespace):
    """Doctests print arrays and numbers the same on every numpy 2.x: numpy 1.25's scalar repr
    (``0.5``, not ``np.float64(0.5)``), 8 digits, ``np`` in the namespace (unit tests are left
    as they are)."""
    if not isinstance(request.node, DoctestItem):
        yield
        return
    doctest_namespace["np"] = np
    with np.printoptions(precision=8, suppress=False, legacy="1.25"):
        yield
