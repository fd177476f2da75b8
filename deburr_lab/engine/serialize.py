"""The command line's outputs of a :class:`~deburr_lab.engine.results.ScanResult`: the ``scan --json``
document written from the arrays, and the one-line summary of the profiles without a model.

:func:`scan_json_bytes` gives the bytes of ``json.dumps({"profiles": [{"profile": id,
**result.profile(i).to_json_dict()} ...]}, allow_nan=False, separators=(",", ":")) + "\\n"``
without building the per-profile dictionaries of thousands of numbers: the small fields go
through :func:`json.dumps`, the per-row lists (``inlier``, ``burr``, ``distance_mm``) and the
cutter path through compiled writers (``_json_kernels``) that format every number as Python's
``repr(round(v, 6))`` does. ``tests/test_serialize.py`` holds the two against each other.
"""
from __future__ import annotations

import json
import math
import re
from collections import Counter

import numpy as np

import deburr_lab.engine._json_kernels as K
from deburr_lab.engine.results import MM_DIGITS, PARAM_DIGITS, PVALUE_DIGITS, round_mm, round_sig
from deburr_lab.progress import progress_bar

__all__ = ["scan_json_bytes", "profile_json_bytes", "failure_summary", "fallback_summary",
           "short_reason", "round_mm_array", "mm_list_bytes", "flag_list_bytes", "dumps_bytes"]

_DUMPS = dict(allow_nan=False, separators=(",", ":"))


def _dumps(obj):
    return json.dumps(obj, **_DUMPS)


def dumps_bytes(obj):
    """``json.dumps(obj, allow_nan=False, separators=(",", ":"))`` as ASCII bytes: the command
    line's JSON layout."""
    return _dumps(obj).encode("ascii")


def round_mm_array(values):
    """``[round(v, 6) for v in values]`` as an array (Python's rounding, NaN kept): what a
    distance becomes in the JSON."""
    values = np.ascontiguousarray(values, dtype=np.float64)
    out = np.empty_like(values)
    if not K.round_mm(values, out):
        out = np.array([v if v != v else round(v, MM_DIGITS) for v in values.ravel().tolist()],
                       dtype=np.float64).reshape(values.shape)
    return out


def mm_list_bytes(values, width=0):
    """``json.dumps([round(v, 6) ...])`` of a float array, as bytes (``null`` for NaN and
    infinities: :func:`~deburr_lab.engine.results.round_mm`; rows of ``width``)."""
    values = np.ascontiguousarray(values, dtype=np.float64)
    if values.size == 0:
        return b"[]"
    out = np.empty(26 * values.size + 4 * (values.size // max(width, 1)) + 2, dtype=np.uint8)
    out[0] = 91
    end = K.write_mm(values, out, 1, width)
    if end < 0:
        if width:
            rows = [[round_mm(v) for v in row] for row in values.reshape(-1, width).tolist()]
        else:
            rows = [round_mm(v) for v in values.tolist()]
        return _dumps(rows).encode("ascii")
    out[end] = 93
    return out[: end + 1].tobytes()


def flag_list_bytes(mask):
    """``json.dumps(mask.astype(int).tolist())`` of a bool row, as bytes."""
    mask = np.ascontiguousarray(mask, dtype=np.bool_)
    if mask.size == 0:
        return b"[]"
    out = np.empty(2 * mask.size + 1, dtype=np.uint8)
    out[0] = 91
    end = K.write_flags(mask, out, 1)
    out[end] = 93
    return out[: end + 1].tobytes()


def profile_json_bytes(result, i, profile_key=True):
    """Profile ``i`` of ``result`` as its JSON object (bytes), with ``"profile"`` first when
    ``profile_key``: the bytes of ``json.dumps`` of ``result.profile(i).to_json_dict()``."""
    head = f'{{"profile":{int(result.batch.ids[i])},' if profile_key else "{"
    if not result.ok[i]:
        failure = result.profile(i).to_json_dict()
        return (head + _dumps(failure)[1:]).encode("ascii")
    f = result.found
    params = {k: round_sig(v, PARAM_DIGITS) for k, v in result.model_of(i).params.items()}
    segments = result.segments_json(i)
    corner = result.vertex_of(i)
    path = result.toolpath_of(i).points
    if not (math.isfinite(float(np.add.reduce(path, axis=None))) or np.isfinite(path).all()):
        # what json.dumps(allow_nan=False) says of it
        raise ValueError("Out of range float values are not JSON compliant")
    parts = [
        (head + f'"model":{_dumps(str(result.model[i]))},"params":{_dumps(params)},'
         f'"r2":{_dumps(round_mm(result.r2[i]))},"eps_mm":{_dumps(round_mm(f.eps[i]))},'
         f'"n_points":{int(result.batch.n_points[i])},"n_valid":{int(result.batch.n_valid[i])},'
         f'"iterations":{int(result.iterations[i])},"inlier":').encode("ascii"),
        flag_list_bytes(result.row_slice(result.inlier, i)),
        b',"burr":', flag_list_bytes(result.row_slice(result.burr, i)),
        b',"distance_mm":', mm_list_bytes(result.row_slice(result.distance, i)),
        (f',"burrs":{_dumps(segments)},"corner":'
         f'{_dumps(None if corner is None else [round_mm(v) for v in corner])},'
         f'"toolpath":').encode("ascii"),
        mm_list_bytes(path.reshape(-1), 4) if path.size else b"[]",
        (f',"burr_present":{_dumps(bool(f.present[i]))},'
         f'"pvalue":{_dumps(round_sig(f.pvalue[i], PVALUE_DIGITS))},'
         f'"fallback":{_dumps(result.fallback[i])}}}').encode("ascii"),
    ]
    return b"".join(parts)


def scan_json_bytes(result, progress=False):
    """The ``scan --json`` document of ``result`` (``{"profiles": [...]}`` and a newline);
    ``progress`` (:func:`deburr_lab.progress.progress_bar`) over its profiles."""
    parts = []
    with progress_bar(progress, len(result), unit="profile", min_total=20) as bar:
        for i in range(len(result)):
            parts.append(profile_json_bytes(result, i))
            bar.update(1)
    return b'{"profiles":[' + b",".join(parts) + b"]}\n"


_DETAIL = re.compile(r"\s*\(.*\)\s*$")


def short_reason(reason):
    """A reason without its numbers and details, for counting: ``"corner: no second face"``,
    ``"too few valid points"``, ``"all dropouts"``."""
    if reason.startswith("only ") and "valid points" in reason:
        return "too few valid points"
    if reason.startswith("all ") and reason.endswith("dropouts"):
        return "all dropouts"
    if reason == "the profile has no points":
        return "no points"
    if " fit failed: " in reason:
        family, why = reason.split(" fit failed: ", 1)
        return f"{family}: {_DETAIL.sub('', why)}"
    return _DETAIL.sub("", reason)


def failure_summary(result):
    """``"267 of 750 profiles not fitted (corner: no second face)"``: the profiles without a
    model and why, the most common reason first (each with its count when there are several)."""
    reasons = Counter(short_reason(why) for _, why in result.failures())
    n_bad = sum(reasons.values())
    if len(reasons) == 1:
        why = next(iter(reasons))
    else:
        why = "; ".join(f"{k}: {v}" for k, v in sorted(reasons.items(), key=lambda kv: -kv[1]))
    return f"{n_bad} of {len(result)} profiles not fitted ({why})"


def fallback_summary(result):
    """``"25 of 426 profiles fitted by a stand-in (corner -> line: 20, corner -> poly3: 5)"``,
    or "" when every fitted profile has its family's own model (the ``fallback`` field)."""
    kinds = Counter(f"{result.model[i]} -> {f}" for i, f in enumerate(result.fallback)
                    if f is not None)
    if not kinds:
        return ""
    n = sum(kinds.values())
    why = ", ".join(f"{k}: {v}" for k, v in sorted(kinds.items(), key=lambda kv: -kv[1]))
    return f"{n} of {len(result)} profiles fitted by a stand-in ({why})"
