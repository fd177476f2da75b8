from deburr_lab import warmup


def test_warm_up_runs_every_compiled_path():
    times = warmup.warm_up(verbose=False)
    assert set(times) == {name for name, _ in warmup.STEPS}
    assert all(t >= 0 for t in times.values())
