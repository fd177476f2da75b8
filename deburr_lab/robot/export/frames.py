"""Frames shared by every exporter: the part in the robot's base, the TCP frame of each row.

Poses on the command line (``--base``, ``--tool``) are ``x,y,z,a,b,c``: a translation in mm
and KUKA's A, B, C angles in degrees, intrinsic Z-Y'-X'' (``R = Rz(a) Ry(b) Rx(c)``) for every
format, so one pose means the same in all of them. ``--base`` places the part frame (the frame
of the tool-path CSV) in the robot's base frame: every target is ``base @ row``. ``--tool`` is
the TCP in the flange frame (3 values: a translation only).

The TCP frame of a row (what the robot's orientation fixes): **z** along the approach direction,
from the spindle out through the tip, ``-(i, j, k)`` (ABB, UR and Siemens TRAORI keep the tool's
z along it; on a KUKA set the tool frame's direction to Z, or rotate ``--tool``). The tool axis
alone leaves the rotation about it free; the rule that fixes it: **x** starts along the
direction of travel of the first cut (projected normal to the axis), and from row to row turns
only with the axis - it is carried by the smallest rotation that takes the previous row's axis
onto this row's (a rotation-minimising frame), so the tool never spins about its own axis and
the wrist never winds up along bow loops and reversals. **y** = z x x.

Examples
--------
>>> import numpy as np
>>> T = pose_matrix([10, 0, 0, 90, 0, 0])
>>> (T[:3, :3] @ [1.0, 0, 0]).round(6).tolist(), T[:3, 3].tolist()
([0.0, 1.0, 0.0], [10.0, 0.0, 0.0])
>>> xyzabc(T).round(6).tolist()
[10.0, 0.0, 0.0, 90.0, 0.0, 0.0]
"""
from __future__ import annotations

import math
import re
import warnings
from pathlib import Path

import numpy as np

from deburr_lab.errors import DataError

__all__ = ["pose_matrix", "xyzabc", "parse_pose", "tool_frames", "targets", "program_name",
           "quaternion_wxyz", "matrix_from_wxyz", "rotvec", "matrix_from_rotvec", "abc",
           "matrix_from_abc"]


def _rotation():
    from scipy.spatial.transform import Rotation

    return Rotation


def matrix_from_abc(a, b, c):
    """Rotation matrix of KUKA angles (deg): intrinsic Z-Y'-X'' (``Rz(a) Ry(b) Rx(c)``)."""
    return _rotation().from_euler("ZYX", np.column_stack([a, b, c]) if np.ndim(a) else
                                  [a, b, c], degrees=True).as_matrix()


def abc(R):
    """KUKA A, B, C (deg) of rotation matrices ``(N, 3, 3)`` -> ``(N, 3)``.

    At B = +/-90 degrees (gimbal lock) A and C are not unique; scipy's choice reproduces the
    matrix, which is what the controller needs.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)    # gimbal lock: the matrix is still exact
        return _rotation().from_matrix(R).as_euler("ZYX", degrees=True)


def quaternion_wxyz(R):
    """Unit quaternions ``(N, 4)`` in ABB's order q1..q4 = w, x, y, z, with w >= 0."""
    q = _rotation().from_matrix(R).as_quat()          # scipy: x, y, z, w
    q = np.column_stack([q[:, 3], q[:, :3]])
    return np.where(q[:, :1] < 0, -q, q)


def matrix_from_wxyz(q):
    q = np.atleast_2d(np.asarray(q, dtype=float))
    return _rotation().from_quat(np.column_stack([q[:, 1:], q[:, :1]])).as_matrix()


def rotvec(R):
    """Rotation vectors ``(N, 3)`` (axis * angle, rad): UR's ``rx, ry, rz``."""
    return _rotation().from_matrix(R).as_rotvec()


def matrix_from_rotvec(v):
    return _rotation().from_rotvec(np.atleast_2d(np.asarray(v, dtype=float))).as_matrix()


def pose_matrix(values):
    """4x4 pose of ``x, y, z`` (mm) and optional ``a, b, c`` (deg, KUKA convention)."""
    v = np.asarray(values, dtype=float).ravel()
    if v.size not in (3, 6) or not np.isfinite(v).all():
        raise DataError(None, f"a pose is 3 or 6 finite numbers x,y,z[,a,b,c], got {values!r}")
    T = np.eye(4)
    T[:3, 3] = v[:3]
    if v.size == 6:
        T[:3, :3] = matrix_from_abc(*v[3:])
    return T


def xyzabc(T):
    """``[x, y, z, a, b, c]`` of a 4x4 pose."""
    T = np.asarray(T, dtype=float)
    return np.concatenate([T[:3, 3], abc(T[None, :3, :3])[0]])


def parse_pose(text, option="--base", allow=(6,)):
    """A pose option ``x,y,z,a,b,c`` (or ``x,y,z`` where ``3 in allow``) -> 4x4; DataError if bad."""
    parts = [p for p in re.split(r"[,\s]+", str(text).strip()) if p]
    want = " or ".join({3: "x,y,z", 6: "x,y,z,a,b,c"}[n] for n in allow)
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise DataError(None, f"{option} must be {want} (mm, deg), got {text!r}") from None
    if len(values) not in allow or not all(math.isfinite(v) for v in values):
        raise DataError(None, f"{option} must be {want} (finite mm, deg), got {text!r}")
    return pose_matrix(values)


def _first_travel(position, axis, cut):
    """Unit direction of travel at the first cut row, normal to its axis (None if undefined)."""
    rows = np.flatnonzero(cut) if np.any(cut) else np.arange(len(position))
    for r in rows:
        for a, b in ((r, r + 1), (r - 1, r)):
            if 0 <= a and b < len(position):
                d = position[b] - position[a]
                d = d - (d @ axis[r]) * axis[r]
                if np.linalg.norm(d) > 1e-9:
                    return int(r), d / np.linalg.norm(d)
    return int(rows[0]), None


def _carry(x, z_from, z_to):
    """x turned by the smallest rotation taking z_from onto z_to (3-tuples)."""
    k = (z_from[1] * z_to[2] - z_from[2] * z_to[1], z_from[2] * z_to[0] - z_from[0] * z_to[2],
         z_from[0] * z_to[1] - z_from[1] * z_to[0])
    s = math.sqrt(k[0] ** 2 + k[1] ** 2 + k[2] ** 2)
    c = z_from[0] * z_to[0] + z_from[1] * z_to[1] + z_from[2] * z_to[2]
    if s > 1e-12:
        u = (k[0] / s, k[1] / s, k[2] / s)
        dot = u[0] * x[0] + u[1] * x[1] + u[2] * x[2]
        cr = (u[1] * x[2] - u[2] * x[1], u[2] * x[0] - u[0] * x[2], u[0] * x[1] - u[1] * x[0])
        x = tuple(x[i] * c + cr[i] * s + u[i] * dot * (1 - c) for i in range(3))
    # project onto the plane normal to z_to (drift, and antiparallel axes)
    d = x[0] * z_to[0] + x[1] * z_to[1] + x[2] * z_to[2]
    x = (x[0] - d * z_to[0], x[1] - d * z_to[1], x[2] - d * z_to[2])
    n = math.sqrt(x[0] ** 2 + x[1] ** 2 + x[2] ** 2)
    return (x[0] / n, x[1] / n, x[2] / n)


def tool_frames(position, axis, cut=None):
    """TCP frames ``(N, 3, 3)`` (columns x, y, z) of path rows, in the part frame.

    Parameters
    ----------
    position, axis : (N, 3) float
        TCPs and unit tool axes (tip -> spindle).
    cut : (N,) bool, optional
        Cut rows (the first one's travel starts x).

    Returns
    -------
    (N, 3, 3) float
        z = -axis; x by the rotation-minimising rule of the module docstring; y = z x x.
    """
    p = np.asarray(position, dtype=float)
    z = -np.asarray(axis, dtype=float)
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    n = len(p)
    cut = np.zeros(n, bool) if cut is None else np.asarray(cut, bool)
    start, x0 = _first_travel(p, -z, cut)
    if x0 is None:
        seed = np.eye(3)[int(np.argmin(np.abs(z[start])))]
        x0 = np.cross(seed, z[start])
        x0 /= np.linalg.norm(x0)
    zs = [tuple(r) for r in z.tolist()]
    xs = [None] * n
    xs[start] = tuple(x0.tolist())
    for i in range(start + 1, n):
        xs[i] = _carry(xs[i - 1], zs[i - 1], zs[i])
    for i in range(start - 1, -1, -1):
        xs[i] = _carry(xs[i + 1], zs[i + 1], zs[i])
    x = np.asarray(xs, dtype=float)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=2)


def targets(path, base=None):
    """Targets of a path in the robot's base frame: positions ``(N, 3)`` mm, rotations ``(N, 3, 3)``."""
    R = tool_frames(path.position, path.axis, path.is_cut)
    p = np.asarray(path.position, dtype=float)
    if base is None:
        return p.copy(), R
    B = np.asarray(base, dtype=float)
    return p @ B[:3, :3].T + B[:3, 3], np.einsum("ij,njk->nik", B[:3, :3], R)


def program_name(stem, max_len=24, upper=False):
    """A program identifier from a file stem: letters, digits, '_', starting with a letter."""
    name = re.sub(r"[^A-Za-z0-9_]", "_", str(stem)) or "deburr"
    if not name[0].isalpha():
        name = "p_" + name
    name = name[:max_len]
    return name.upper() if upper else name


def read_with_parts(file, parse, part_ext, what):
    """A written main program and the parts it calls, parsed and joined in call order (the
    round-trip reader of KRL, RAPID and URScript).

    Parameters
    ----------
    file : path
    parse : callable
        ``parse(text, source) -> (position (N, 3), rotation (N, 3, 3), speed (N,), tool or None,
        calls [(row, name)])``: the format's own parser.
    part_ext : str
        Suffix of a part file beside the main one.
    what : str
        The format's word for a called part, for the error ("subprogram", "procedure", ...).

    Returns
    -------
    dict
        ``position``, ``rotation``, ``speed`` of every move, ``tool`` (4, 4; identity if none).
    """
    file = Path(file)
    pos, rot, speed, tool, calls = parse(file.read_text(), file)
    pieces = [(pos, rot, speed)]
    for _, name in calls:
        part = file.with_name(name + part_ext)
        if not part.is_file():
            raise DataError(file, f"called {what} {name} not found beside it ({part.name})")
        pieces.append(parse(part.read_text(), part)[:3])
    return {"position": np.vstack([p[0] for p in pieces]),
            "rotation": np.concatenate([p[1] for p in pieces]),
            "speed": np.concatenate([p[2] for p in pieces]),
            "tool": np.eye(4) if tool is None else tool}
