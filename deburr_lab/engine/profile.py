"""One profile or a whole scan through the engine (:func:`deburr_lab.engine.run`): model, robust fit,
burrs, cutter path (Fig. 1, S130-S160).

:func:`process_profile` is a batch of one; :func:`process_scan` a scan's batch, its profiles
tracked from one to the next. Both give :class:`~deburr_lab.engine.results.ProfileResult`
objects whose :meth:`~deburr_lab.engine.results.ProfileResult.to_json_dict` is exactly the
command line's per-profile JSON; :func:`run_scan` gives the arrays
(:class:`~deburr_lab.engine.results.ScanResult`) without making them.
"""
from __future__ import annotations

from deburr_lab.engine.batch import Batch
from deburr_lab.engine.options import Options, check_model_name
from deburr_lab.engine.stages import run
from deburr_lab.errors import DataError
from deburr_lab.seeds import Seeds, profile_seeds

__all__ = ['process_profile', 'process_scan', 'run_scan', 'profile_seeds', 'check_model_name']


def process_profile(x, z, valid=None, *, model="line", rng=None, tracker=None, source=None,
                    profile_id=None, **kwargs):
    """Fit, detect burrs and place the cutter on one profile.

    Parameters
    ----------
    x, z : (M,) array
        Profile rows, mm (z NaN at dropouts).
    valid : (M,) bool, optional
        Rows with a measurement (default: finite z).
    model : str, optional
        ``"line"`` (default), ``"poly1"``..``"poly6"``, ``"circle"``, ``"ellipse"``,
        ``"superellipse"``, ``"corner"`` or ``"auto"``.
    eps : float or "auto", optional
        Allowable boundary error, mm (:func:`deburr_lab.burrs.find_burrs`).
    sensor : (2,) array_like, optional
        Sensor position ``(x, z)``; default above the profile.
    tool_radius : float, optional
        Cutter radius, mm (default 3).
    threshold, probability : optional
        RANSAC inlier distance (None: automatic) and success probability (0.99).
    rng : {numpy.random.Generator, int}, optional
    tracker : fit.Tracker, optional
        Carries the previous profile's model from call to call (:meth:`fit.Tracker.fit` tries it
        first and falls back to a cold start when the section changed).
    source : str, optional
        File name, used in error messages.
    step, lead, mode, whole : optional
        Cutter path options (:func:`deburr_lab.toolpath.cutter_path`; 0.1 mm, 1 mm, "flank", False).
    profile_id : int, optional

    Returns
    -------
    ProfileResult

    Raises
    ------
    DataError
        Mismatched arrays, all dropouts, fewer valid points than the model needs, unknown model,
        failed fit; always naming ``source``.

    Examples
    --------
    >>> import numpy as np
    >>> x = np.linspace(-10.0, 10.0, 2001)
    >>> z = np.random.default_rng(1).normal(0.0, 0.003, x.size)
    >>> z[900:940] += 0.2                          # a 0.2 mm burr at x = -1.0 .. -0.6
    >>> res = process_profile(x, z, model="line", rng=0)
    >>> res.model_name, res.burr_present, [round(s.height_mm, 1) for s in res.burrs.segments]
    ('line', True, [0.2])
    """
    try:
        requested = check_model_name(model, source)
        options = Options.take(kwargs)
        if kwargs:
            raise TypeError(f"process_profile() got unexpected keyword arguments "
                            f"{', '.join(sorted(kwargs))}")
        import numpy as np

        x = np.asarray(x, dtype=float).ravel()
        z = np.asarray(z, dtype=float).ravel()
        if x.shape != z.shape:
            raise DataError(source, f"x and z differ in length ({x.size} and {z.size})")
        if valid is not None:
            valid = np.asarray(valid, dtype=bool).ravel()
            if valid.shape != x.shape:
                raise DataError(source, f"valid has {valid.size} rows, x has {x.size}")
        ids = None if profile_id is None else [int(profile_id)]
        batch = Batch.from_arrays(x[None, :], z[None, :], None if valid is None else valid[None],
                                  ids=ids, source=source)
        result = run(batch, requested, options=options, seeds=Seeds.given([rng]),
                     tracker=tracker, progress=False)
    except DataError as err:
        if err.path is None and source is not None:
            raise DataError(source, err.message) from None
        raise
    if not result.ok[0]:
        raise DataError(source, result.reason[0])
    return result.profile(0)


def run_scan(scan, *, model="line", rng=None, track=True, progress=None, source=None,
             **kwargs):
    """Every profile of a scan through the engine, as arrays.

    Parameters
    ----------
    scan : io.Scan
    model : str, optional
        As for :func:`process_profile` (``"auto"`` selects per profile).
    rng : {numpy.random.Generator, int}, optional
        Profile ``i`` gets the int seed :func:`profile_seeds` ``(rng, len(scan))[i]`` (one
        vectorised draw ``np.random.default_rng(rng).integers(0, 2**32, size=n)``; an int seeds
        the compiled sampler directly, so its warm and cold fits use the same seed).
    track : bool, optional
        Track the model from profile to profile (per family).
    progress : bool, None or deburr_lab.progress.Reporter, optional
        Progress on stderr (:func:`deburr_lab.progress.progress_bar`; None: a tqdm bar only on a
        terminal and for more than 20 profiles).
    source : str, optional
        File name for messages (default ``scan.source``).
    **kwargs
        :class:`~deburr_lab.engine.options.Options` (eps, sensor, tool_radius, threshold, ...).

    Returns
    -------
    ScanResult
    """
    source = scan.source if source is None else source
    requested = check_model_name(model, source)
    options = Options.take(kwargs)
    if kwargs:
        raise TypeError(f"run_scan() got unexpected keyword arguments {', '.join(sorted(kwargs))}")
    batch = Batch.from_scan(scan, source=source)
    return run(batch, requested, options=options,
               seeds=Seeds.ints(profile_seeds(rng, len(batch))), track=track, progress=progress)


def process_scan(scan, *, model="line", rng=None, track=True, progress=None, source=None,
                 **kwargs):
    """Run every profile of a scan through the engine, in order (:func:`run_scan`).

    Yields
    ------
    ProfileResult or ProfileFailure
        A profile that cannot be processed yields a :class:`ProfileFailure` with the reason.
    """
    yield from run_scan(scan, model=model, rng=rng, track=track, progress=progress,
                        source=source, **kwargs)
