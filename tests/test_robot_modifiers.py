"""deburr_lab.robot.modifiers and .build: each path modifier against a known answer."""
import math

import numpy as np
import pytest

from deburr_lab.errors import DataError
from deburr_lab.robot import modifiers as mods
from deburr_lab.robot.build import PathOptions, build_toolpath, place_span
from deburr_lab.robot.path import BurrSpan, arclength
from deburr_lab.robot.tool import Cutter


def arc_span(n=40, radius=30.0, height=0.5, burr_id=0, edge=-1, noise=0.0, rng=None):
    """Contacts on a circle of ``radius`` in the plane z = 0, normals +z (tilted by ``noise`` rad)."""
    gen = np.random.default_rng(rng)
    a = np.linspace(0.0, 1.0, n)
    contact = np.column_stack([radius * np.cos(a), radius * np.sin(a), np.zeros(n)])
    tangent = np.column_stack([-np.sin(a), np.cos(a), np.zeros(n)])
    normal = np.tile([0.0, 0.0, 1.0], (n, 1)) + noise * gen.normal(size=(n, 3))
    return BurrSpan(contact, normal, tangent, np.full(n, height), np.full(n, 0.3 * height),
                    burr_id=burr_id, edge=edge)


def test_resample_spacing_is_uniform_and_at_most_step():
    span = arc_span(n=7)
    out = mods.resample_span(span, 0.3)
    gaps = np.linalg.norm(np.diff(out.contact, axis=0), axis=1)
    assert gaps.max() <= 0.3 + 1e-12
    # equal steps along the input polyline; a chord across one of its vertices is a bit shorter
    np.testing.assert_allclose(gaps, np.median(gaps), rtol=5e-3)
    np.testing.assert_allclose(out.contact[[0, -1]], span.contact[[0, -1]], atol=1e-12)
    straight = BurrSpan([[0, 0, 0.0], [1.0, 0, 0], [10.0, 0, 0]], [[0, 0, 1.0]] * 3,
                        [[1.0, 0, 0]] * 3, 0.1, 0.1)
    steps = np.diff(mods.resample_span(straight, 0.3).contact[:, 0])
    np.testing.assert_allclose(steps, 10.0 / 34, rtol=1e-12)
    # heights are interpolated linearly in arc length: a linear profile is reproduced exactly
    lin = BurrSpan(span.contact, span.normal, span.direction, arclength(span.contact),
                   span.area)
    res = mods.resample_span(lin, 0.3)
    total = arclength(span.contact)[-1]
    np.testing.assert_allclose(res.height, np.linspace(0.0, total, len(res)), atol=1e-9)


@pytest.mark.parametrize("rate", [1.0, 5.0, 20.0])
def test_limit_rate_bounds_the_turn_and_keeps_unit_vectors(rate):
    rng = np.random.default_rng(3)
    v = np.tile([0.0, 0.0, 1.0], (200, 1)) + 0.2 * rng.normal(size=(200, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    s = np.cumsum(rng.uniform(0.05, 0.3, 200))
    out = mods.limit_rate(v, s, rate)
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), 1.0, atol=1e-12)
    turn = mods.angles_deg(out[:-1], out[1:])
    assert np.all(turn <= rate * np.diff(s) + 1e-9)
    assert np.all(mods.angles_deg(out, v) < 90.0)            # never flipped


def test_limit_rate_leaves_a_smooth_sequence_alone_and_spreads_a_kink():
    s = np.arange(21.0)
    smooth = np.column_stack([np.sin(np.radians(s)), np.zeros(21), np.cos(np.radians(s))])
    np.testing.assert_allclose(mods.limit_rate(smooth, s, 2.0), smooth, atol=1e-15)
    kink = np.where((s < 10)[:, None], [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    out = mods.limit_rate(kink, s, 10.0)
    turn = mods.angles_deg(out[:-1], out[1:])
    assert turn.max() <= 10.0 + 1e-9
    # the 90 degree turn is spread over both sides of the kink, not lagged after it
    tilt = mods.angles_deg(out, np.tile([0.0, 0.0, 1.0], (21, 1)))
    assert tilt[9] > 20.0 and tilt[10] < 70.0
    assert tilt[0] < 1e-9 and abs(tilt[-1] - 90.0) < 1e-9


def test_limit_rate_is_not_fooled_by_antiparallel_vectors():
    v = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]])
    out = mods.limit_rate(v, np.array([0.0, 1.0]), 30.0)
    assert mods.angles_deg(out[:1], out[1:])[0] <= 30.0 + 1e-9
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), 1.0)


def test_lead_arc_is_tangent_in_the_plane_of_motion_and_above_the_surface():
    p, t, n = np.array([1.0, 2.0, 3.0]), np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.3, 1.0])
    n_perp = n / np.linalg.norm(n)
    for entry in (True, False):
        arc = mods.lead_arc(p, t, n, 2.0, max_step_deg=5.0, entry=entry)
        assert len(arc) == 18
        centre = p + 2.0 * n_perp
        np.testing.assert_allclose(np.linalg.norm(arc - centre, axis=1), 2.0, atol=1e-12)
        binormal = np.cross(t, n_perp)
        np.testing.assert_allclose((arc - p) @ binormal, 0.0, atol=1e-12)   # in plane (t, n)
        assert np.all((arc - p) @ n_perp >= -1e-12)                        # above the tangent plane
        joint = (p - arc[-1]) if entry else (arc[0] - p)
        angle = math.degrees(math.acos(joint @ t / np.linalg.norm(joint)))
        assert angle <= 2.5 + 1e-9                    # half the arc step: tangent at the joint
        far = arc[0] if entry else arc[-1]
        np.testing.assert_allclose(far, p + 2.0 * n_perp + (-2.0 if entry else 2.0) * t,
                                   atol=1e-12)


def test_depth_offsets_remove_at_most_max_depth_and_end_on_the_nominal():
    h = np.array([0.0, 0.4, 1.0, 2.3, 3.0])
    off = mods.depth_offsets(h, 1.0)
    assert off.shape == (3, 5)
    removed = np.vstack([h, off[:-1]]) - off
    assert np.all(removed <= 1.0 + 1e-12) and np.all(removed >= 0)
    np.testing.assert_array_equal(off[-1], 0.0)
    np.testing.assert_allclose(removed.sum(axis=0), h)
    assert mods.depth_offsets(h, None).shape == (1, 5)
    # a sliver above a whole number of depths is shared, not a pass of its own
    sliver = mods.depth_offsets(np.array([3.0014, 1.0]), 1.0)
    assert sliver.shape == (3, 2)
    cut = np.vstack([[3.0014, 1.0], sliver[:-1]]) - sliver
    assert cut.max() <= 1.0 * (1 + mods.DEPTH_SLACK) and np.all(sliver[-1] == 0)
    assert mods.depth_offsets(np.array([3.02]), 1.0).shape == (4, 1)
    strict = mods.depth_offsets(np.array([3.0014]), 1.0, slack=0.0)
    assert strict.shape == (4, 1) and np.all(np.diff(np.r_[[3.0014], strict[:, 0]]) >= -1.0)


def test_feed_keeps_a_constant_removal_rate():
    area = np.array([0.05, 0.1, 0.2, 0.4, 0.0])
    feed, q = mods.feed_from_area(area, feed=30.0, feed_min=5.0)
    assert q == pytest.approx(5.0 * 0.4)
    inside = (feed > 5.0) & (feed < 30.0)
    np.testing.assert_allclose(feed[inside] * area[inside], q)
    assert feed[3] == 5.0 and feed[0] == 30.0 and feed[4] == 30.0
    feed2, q2 = mods.feed_from_area(area, 30.0, 5.0, mrr=3.0)
    assert q2 == 3.0 and feed2[2] == pytest.approx(15.0)
    with pytest.raises(DataError, match="must not exceed"):
        mods.feed_from_area(area, 5.0, 10.0)


def test_order_follows_the_edge_and_reverses_burrs():
    """Burrs cut from a line in a known order, shuffled and some reversed, come back in order."""
    x0 = np.arange(6) * 10.0
    spans = []
    for k, x in enumerate(x0):
        c = np.column_stack([np.linspace(x, x + 5.0, 6), np.zeros(6), np.zeros(6)])
        sp = BurrSpan(c, [[0, 0, 1.0]] * 6, [[1.0, 0, 0]] * 6, 0.3, 0.1, burr_id=k, edge=0)
        spans.append(sp.reversed() if k % 2 else sp)
    # a burr on another edge, nearer to burr 2 than burr 3 is
    other = BurrSpan([[25.0, 3.0, 0.0], [26.0, 3.0, 0.0]], [[0, 0, 1.0]] * 2, [[1.0, 0, 0]] * 2,
                     0.3, 0.1, burr_id=99, edge=1)
    shuffled = [spans[k] for k in (3, 0, 5, 2, 1, 4)] + [other]
    out = mods.order_spans(shuffled, start=[-5.0, 0.0, 0.0])
    assert [sp.burr_id for sp in out] == [0, 1, 2, 3, 4, 5, 99]
    assert all(sp.contact[0, 0] < sp.contact[-1, 0] for sp in out[:6])   # all run along +x


def test_link_points_lift_clear_of_the_part():
    def plane(points):                 # distance to the half-space z <= 0 (a floor)
        return np.maximum(np.asarray(points)[:, 2], 0.0)

    pts = mods.link_points([0, 0, 1.0], [100, 0, 1.0], [0, 0, 1.0], 20.0, clearance=8.0,
                           distance=plane)
    assert len(pts) == 4
    assert np.all(plane(pts) >= 8.0 - 1e-9)
    np.testing.assert_allclose(pts[:, 2], pts[0, 2])          # lifted as one, no bumps
    straight = mods.link_points([0, 0, 1.0], [100, 0, 1.0], [0, 0, 1.0], 20.0)
    np.testing.assert_allclose(straight[:, 2], 1.0)


def test_build_toolpath_rows_passes_and_links():
    low = arc_span(height=0.5, burr_id=0)
    high = BurrSpan(low.contact + [5.0, 40.0, 0.0], low.normal, low.direction,
                    np.full(len(low), 2.4), low.area, burr_id=1)
    path = build_toolpath([low, high], Cutter(placement="end"), max_depth=1.0, step=0.5)
    # burr 1 is 2.4 mm high: three passes, each with its approach and retract
    passes = {int(b): sorted(set(path.pass_no[(path.burr_id == b) & path.is_cut].tolist()))
              for b in (0, 1)}
    assert passes == {0: [1], 1: [1, 2, 3]}
    assert np.sum(path.kind == "approach") == 4 and np.sum(path.kind == "retract") == 4
    links = path.kind == "link"
    between = path.burr_id[links]
    assert (between == -1).sum() >= 1                 # at least one waypoint between the burrs
    assert np.all(path.pass_no[links] == 0)
    # each pass: approach, lead_in..., cut..., lead_out..., retract, in that order
    order = {"approach": 0, "lead_in": 1, "cut": 2, "lead_out": 3, "retract": 4}
    for b in (0, 1):
        for k in passes[b]:
            rows = (path.burr_id == b) & (path.pass_no == k)
            ranks = [order[x] for x in path.kind[rows]]
            assert ranks == sorted(ranks)
    # passes alternate direction; the last one runs on the nominal (end face on the contact)
    cut1 = path.position[(path.burr_id == 1) & path.is_cut]
    p1 = path.position[(path.burr_id == 1) & (path.pass_no == 1) & path.is_cut]
    p2 = path.position[(path.burr_id == 1) & (path.pass_no == 2) & path.is_cut]
    p3 = path.position[(path.burr_id == 1) & (path.pass_no == 3) & path.is_cut]
    np.testing.assert_allclose(p1[0, :2], p2[-1, :2], atol=1e-9)
    np.testing.assert_allclose(p1[:, 2], 1.4, atol=1e-9)
    np.testing.assert_allclose(p3[:, 2], 0.0, atol=1e-9)
    assert len(cut1) == 3 * len(p1)
    # approach points are clearance above the lead-in start
    first_lead = np.flatnonzero(path.kind == "lead_in")[0]
    np.testing.assert_allclose(path.position[first_lead - 1] - path.position[first_lead],
                               [0.0, 0.0, 5.0], atol=1e-9)


def test_build_toolpath_bounds_the_tilt_rate_and_keeps_the_flank_on_its_plane():
    span = arc_span(n=60, noise=0.05, rng=11)
    cutter = Cutter(placement="flank")
    rate = 3.0
    axis, placed = place_span(mods.resample_span(span, 0.25), cutter, rate)
    s = arclength(mods.resample_span(span, 0.25).contact)
    assert np.all(mods.angles_deg(axis[:-1], axis[1:]) <= rate * np.diff(s) + 1e-9)
    np.testing.assert_allclose(np.sum(axis * placed, axis=1), 0.0, atol=1e-12)
    path = build_toolpath([span], cutter, max_tilt_rate=rate)
    cut = path.is_cut
    # TCP = contact + r n_placed - shift axis: r from the contact line, and the rows' axes
    np.testing.assert_allclose(path.axis[cut], axis, atol=1e-12)
    with pytest.raises(DataError, match="unknown path option"):
        build_toolpath([span], cutter, max_tilt=3.0)


def test_bow_over_covers_the_footprint_with_the_end_face():
    ring = np.linspace(0, 2 * np.pi, 48, endpoint=False)
    disc = np.column_stack([4.0 * np.cos(ring), 4.0 * np.sin(ring), np.zeros(48)])
    rng = np.random.default_rng(2)
    inside = rng.uniform(-4, 4, size=(400, 2))
    inside = inside[np.hypot(*inside.T) <= 4.0]
    footprint = np.vstack([disc, np.column_stack([inside, np.zeros(len(inside))])])
    span = mods.bow_over(disc, [0, 0, 1.0], 3.0, radius=3.0, step=0.25)
    assert span.kind == "area"
    d = np.min(np.linalg.norm(footprint[:, None, :] - span.contact[None], axis=2), axis=1)
    assert d.max() <= 0.9 * 3.0 + 0.25                 # under the end face, inside its rim
    path = build_toolpath([span], Cutter(placement="end"), max_depth=1.0)
    assert sorted(set(path.pass_no[path.is_cut].tolist())) == [1, 2, 3]


def test_path_options_defaults_are_documented_values():
    o = PathOptions()
    assert (o.step, o.max_tilt_rate, o.lead_radius, o.clearance, o.max_depth, o.feed,
            o.feed_min) == (0.25, 5.0, 2.0, 5.0, 1.0, 30.0, 5.0)


def test_roll_normals_span_the_two_faces():
    n = np.tile([0.0, 0.0, 1.0], (4, 1))
    t = np.tile([1.0, 0.0, 0.0], (4, 1))
    rolled = mods.roll_normals(n, t, 45.0, passes=5)
    assert rolled.shape == (5, 4, 3)
    np.testing.assert_allclose(np.linalg.norm(rolled, axis=2), 1.0)
    np.testing.assert_allclose(rolled @ [1.0, 0, 0], 0.0, atol=1e-12)          # about the edge
    tilt = mods.angles_deg(rolled[:, 0], n[:1].repeat(5, 0))
    np.testing.assert_allclose(tilt, [45.0, 22.5, 0.0, 22.5, 45.0], atol=1e-9)
    with pytest.raises(DataError, match="odd"):
        mods.roll_normals(n, t, 45.0, passes=4)


def test_an_edge_burr_is_rolled_over_in_passes_face_to_face():
    n = 11
    contact = np.column_stack([np.linspace(0, 10, n), np.zeros(n), np.zeros(n)])
    bisector = np.tile([0.0, -1.0, 1.0], (n, 1)) / math.sqrt(2)
    span = BurrSpan(contact, bisector, np.tile([1.0, 0, 0], (n, 1)), 0.3, 0.1, roll_deg=45.0)
    path = build_toolpath([span], Cutter(placement="end"))
    assert sorted(set(path.pass_no[path.is_cut].tolist())) == [1, 2, 3]
    axes = [path.axis[path.is_cut & (path.pass_no == k)][0] for k in (1, 2, 3)]
    np.testing.assert_allclose(sorted(np.round(np.array(axes) @ [0, 0, 1.0], 9)),
                               [0.0, math.sqrt(0.5), 1.0], atol=1e-9)   # face, bisector, face


def test_a_short_link_round_an_edge_is_lifted():
    def box(points):                 # distance to the quadrant y <= 0, z <= 0 (a square edge)
        p = np.asarray(points)
        return np.hypot(np.maximum(p[:, 1], 0.0), np.maximum(p[:, 2], 0.0))

    a, b = np.array([0.0, 6.0, -1.0]), np.array([0.0, -1.0, 6.0])   # 6 mm off each face
    pts = mods.link_points(a, b, [0, 1.0, 1.0], 20.0, clearance=5.0, distance=box)
    assert len(pts) == 1 and box(pts)[0] >= 5.0 - 1e-9
    assert len(mods.link_points(a, b, [0, 1.0, 1.0], 20.0)) == 0
