"""model="auto": the family is chosen on the consensus set of a robust prefit, so burrs do not
fail every candidate (seeded synthetic profiles with planted family and burrs)."""
import numpy as np
import pytest

from deburr_lab import engine as pipeline
from deburr_lab.sim import synthetic


@pytest.mark.parametrize("family", ["line", "poly2", "poly4", "circle", "corner"])
@pytest.mark.parametrize("seed", [101, 102])
def test_auto_picks_the_planted_family_despite_burrs(family, seed):
    prof = synthetic.make_profile(family, burrs=2, spikes=2, rng=seed)
    res = pipeline.process_profile(prof.x, prof.z, prof.valid, model="auto", rng=seed)
    assert res.model_name == family
    assert res.selection is not None and res.selection.accepted
    found = res.burrs.mask
    tp = np.count_nonzero(found & prof.burr)
    f1 = 2 * tp / (np.count_nonzero(found) + np.count_nonzero(prof.burr))
    assert f1 > 0.9


def test_auto_is_deterministic():
    prof = synthetic.make_profile("poly3", burrs=1, rng=7)
    a = pipeline.process_profile(prof.x, prof.z, prof.valid, model="auto", rng=3).to_json_dict()
    b = pipeline.process_profile(prof.x, prof.z, prof.valid, model="auto", rng=3).to_json_dict()
    assert a == b
