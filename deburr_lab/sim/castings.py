"""A cast-like test part built in code: a block with a parting line, a gate and a riser."""
from __future__ import annotations

import numpy as np

__all__ = ['simple_casting']


def simple_casting(length=60.0, width=30.0, height=24.0, gate_radius=4.0, gate_height=6.0,
                   fillet_sections=24):
    """A small cast-like part: a rounded bar split by a parting plane, with a gate stub.

    The body is a stadium-section bar (two half cylinders and a box) lying along x, its
    parting plane z = 0; a cylindrical gate stub stands on the top face at x = length/4.

    Returns
    -------
    mesh : trimesh.Trimesh
        Watertight, mm. ``metadata`` holds ``parting_plane`` (origin, normal) and ``gate``
        (centre of the stub's top face, radius).
    """
    import trimesh

    r = height / 2.0
    box = trimesh.creation.box(extents=(length, width - height, height))
    ends = []
    for sign in (-1, 1):
        cyl = trimesh.creation.cylinder(radius=r, height=length, sections=fillet_sections * 2)
        cyl.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
        cyl.apply_translation([0, sign * (width - height) / 2.0, 0])
        ends.append(cyl)
    gate = trimesh.creation.cylinder(radius=gate_radius, height=gate_height + 1.0,
                                     sections=fillet_sections)
    gate.apply_translation([length / 4.0, 0, r + gate_height / 2.0 - 0.5])
    mesh = trimesh.boolean.union([box, *ends, gate], engine="manifold")
    mesh.metadata.update(units="mm", parting_plane=((0.0, 0.0, 0.0), (0.0, 0.0, 1.0)),
                         gate=((length / 4.0, 0.0, r + gate_height), gate_radius),
                         watertight=bool(mesh.is_watertight))
    return mesh
