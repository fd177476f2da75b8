"""Every tolerance of the inspection, in one place, with where its value comes from.

The defaults are chosen for laser line scans of machined or cast parts of 20-300 mm (the bundled
CAD parts, the SICK EdgeMatcher3D pair); each can be changed with :func:`dataclasses.replace`.
"""
from dataclasses import dataclass

__all__ = ["Settings", "DEFAULT", "KDTREE_WORKERS"]

# KD-tree queries run in the calling thread: the many small queries of ICP lose more to starting
# threads than they gain on a 2-core machine (profiled: 7 s of 26 in lock waits with workers=-1).
KDTREE_WORKERS = 1


@dataclass(frozen=True)
class Settings:
    """Tolerances of registration, nominal fit and burr detection.

    Attributes
    ----------
    coarse_points : int
        Scan points kept (voxel grid) for the coarse FPFH stage: FPFH + RANSAC cost grows with
        the points, and 2,000-6,000 describe a part of 100-300 voxels across (Rusu et al. 2009,
        FPFH, use 1-5 k points per view).
    normal_radius_vox, feature_radius_vox : float
        Normal and FPFH radii in coarse voxels (open3d's tutorial values: 2 and 5).
    ransac_batches, ransac_batch : int
        RANSAC on the feature correspondences: batches of hypotheses (3 correspondences each).
        20 x 1,000 hypotheses find a 3-sample of 10 % inliers with probability 1 - 1e-9.
    ransac_inlier_vox : float
        A correspondence is an inlier within this many coarse voxels (open3d: 1.5).
    feature_neighbours : int
        Each scan voxel is paired with its nearest reference features in FPFH space (2: the
        right partner is often second on repetitive faces).
    ransac_keep, ransac_verify : int
        Hypotheses kept per batch by correspondence count, and the best of them by count that
        are then judged by geometric fitness (voxels within the inlier distance).
    max_tilt_deg : float
        Coarse hypotheses whose tilt of the sensor axis exceeds this are dropped. Scans look down
        on a part resting in its CAD orientation (z up) within ~10 degrees (issue 14 req. 1);
        30 leaves margin and rules out upside-down mirror solutions of flat parts.
    yaw_candidates : int
        The best coarse pose is also tried turned by k * 360 / yaw_candidates about the sensor
        axis and refined: a multi-start against wrong basins, and the test for ambiguous
        (rotationally symmetric) solutions.
    coarse_starts : int
        Distinct coarse poses (best geometric fitness first) that are refined and scored
        besides the turned copies of the best (a golden scan's own noise and table left the best
        RANSAC pose 16 degrees off, the third best 3).
    max_normal_deg : float
        Golden-scan references: ICP pairs whose normals (scan point's own, reference's) differ
        more get no weight - a wall one scan sees and the other does not, next to the face they
        share (Rusinkiewicz & Levoy 2001, normal compatibility). Not used against meshes, where
        it drops the wall points that hold the part laterally.
    fine_schedule : tuple of (int, float)
        ICP stages ``(points, Tukey k in mm)``: few points and a wide kernel first, then more
        points and a kernel a few noise sigmas wide (coarse to fine).
    final_kernel_sigma : float
        A last ICP stage with a Tukey kernel this many noise sigmas wide (at least 4), so that
        low burrs (0.05 mm at 5 um noise) have no say in the pose.
    fine_iterations : int
        Gauss-Newton steps per stage at most.
    stage_tol, final_tol : float
        mm; a stage ends when a step moves the part by less than this (rotation times the
        reference's extent plus translation). The stages before the last only have to land in
        the next one's kernel: 0.1 um; the last one 0.01 um, 2,000 x below the 0.02 mm target
        (at 1e-6 mm every stage ran its 30 steps: 9 of 13 s of a registration, profiled).
    probe_points, probe_iterations : int
        Points and steps per kernel width when each yaw candidate is refined and scored
        (candidates far off cost the most closest-point queries; 1,000 points and 6 steps
        left angle_block.STL in the half-turned basin in bench_inspect.py: too few).
    max_distance : float
        mm; a scan point is ``matched`` when the reference surface lies within this distance.
        Larger than the tallest burr the issue plants (1 mm) with margin.
    min_fitness : float
        The registration must match at least this fraction of the points it registered
        (segmented part / ROI) ...
    min_overlap : float
        ... and cover at least this fraction of the reference's sensor-side surface sampled in
        the scanned area (both low when the reference is the wrong part).
    min_inliers, inlier_sigma, inlier_floor : float
        ... and at least ``min_inliers`` of the part must lie within ``inlier_sigma`` noise
        sigmas (at least ``inlier_floor`` mm) of the reference: a pose a few degrees off keeps
        its fitness within ``max_distance`` and a small RMSE over its kernel, not this.
    max_rmse_sigma : float
        ... and its RMSE must stay within this many noise sigmas of the scan (plus the reference's
        own noise for a golden scan): a wrong pose leaves residuals spread over the kernel.
    duel_schedule : tuple of (int, float)
        ICP stages ``(points, Tukey k in mm)`` that refine the best coarse candidate and its
        best distinct rival before they are compared (the probes leave both a degree off; a
        first wide stage, or a twin a few degrees off has its walls outside the kernel).
    duel_points : int
        Points on which the two are judged (share each explains).
    ambiguity_margin : float
        The rival is as good as the winner (a symmetric part: an error, not a guess) when it
        explains more than ``1 - ambiguity_margin`` of what the winner explains. 0.01: a plain
        block's half-turn twin explains 0.998 of it (noise), angle_block.STL's 0.978 (its walls
        and holes differ), the next closest bundled part (idler_riser) 0.66.
    distinct_deg, distinct_mm : float
        Poses closer than this are the same solution.
    sigma_floor : float
        mm; noise below this is not believed (float rounding, 1 um: the LJ-X8080's repeatability
        is 0.5 um, issue 2).
    eps_sigma : float
        ``--eps auto``: a point is burr beyond this many noise sigmas (issue 14 req. 2: design
        points beyond 5 sigma must be none).
    prior_offset, prior_slope : float
        The bounded correction of each section segment (profile x reference patch): offset up to
        ``prior_offset`` mm plus this many noise sigmas... (see ``prior_offset_sigma``), and a
        tilt up to ``prior_slope`` (mm/mm) - residual registration error (<= 0.02 mm, 0.02 deg)
        and the form error of a casting over a segment.
    prior_offset_sigma : float
    section_form_tol, section_rmse_factor : float
        ``--nominal section``: no parameter of a section piece's bounded fit may move the curve
        by more than ``section_form_tol + section_rmse_factor * rmse`` mm anywhere on the piece
        (:mod:`~deburr_lab.inspect.section_nominal`). 0.05 mm is a choice, not a standard's value:
        it takes up a casting's form error over one piece (test_inspect_section: a part 0.1 %
        too large, 0.04-0.05 mm off at its ends after registration) and is as low as the lowest
        burr of issue 14 (0.05 mm); burrs are kept out of the fit by its one-sided Tukey weights,
        not by the bound. 3 RMSE: what is left of the registration.
    section_min_points : int
        ``--nominal section``: a piece with fewer scanned points keeps its nominal as it is. Lower
        than ``min_segment_points``: the bounds, not the point count, keep a short piece (a rim,
        a narrow chamfer seen over 5-20 points) from wandering, and a form error left unfitted
        there stands out as burr.
    section_family_rms : float
        A patch's family (selected once, on its first piece) is reused on a later piece while its
        fit to that piece's CAD section leaves an RMS within this fraction of the bound; else the
        piece is selected again.
    min_burr_points : int
        Fewer points are a spike, not a burr (burrs.py uses chains of 4).
    min_segment_points : int
        Segments with fewer points keep the nominal as it is (no correction).
    link_pitch : float
        Burr points closer than this many scan pitches are one region.
    link_eps : float
        Points above this fraction of epsilon (and below it) link burr points into one region
        without being burr (hysteresis; 0.5: 2.5 noise sigmas at the default epsilon).
    segment_jump : float
        mm; burr regions that run on into unmatched points without a larger height step are
        background (table, fixture).
    segment_slope_deg, segment_jump_min : float
        Part segmentation: grid neighbours are one surface when their height step is below
        ``tan(segment_slope_deg)`` pitches (80: a laser line loses steeper walls anyway,
        sensor.py's ``dropout_angle_deg``) and at least ``segment_jump_min`` mm (noise).
    segment_erode_mm : float
        mm; erosion that cuts thin bridges between a part and its fixture before the largest
        blob is taken (the EdgeMatcher3D disk touches its frame along ~1 mm).
    segment_piece : float
        After the bridge-cutting erosion, pieces of the part at least this fraction of the
        largest are kept (shadows split a part into big pieces; a fixture bar erodes to slivers).
    patch_angle_deg : float
        Mesh faces meeting at a smaller dihedral angle are one surface patch (a fillet, a
        cylinder); larger angles are the edges that separate section segments (sections.py
        uses 60 for sharp edges to deburr; 30 splits chamfers from faces as well).
    reference_knn : int
        Golden-scan references: neighbours of the local plane fit.
    support_pitch : float
        Golden-scan references: a scan point is explained only where the golden scan has a
        point within this many pitches of its foot (a grid has one every pitch; more is a
        shadow gap of the golden scan, where a wall the scan sees has no reference).
    """

    coarse_points: int = 4000
    normal_radius_vox: float = 2.5
    feature_radius_vox: float = 5.0
    ransac_batches: int = 20
    ransac_batch: int = 1000
    ransac_inlier_vox: float = 1.5
    feature_neighbours: int = 2
    ransac_keep: int = 20
    ransac_verify: int = 100
    max_tilt_deg: float = 30.0
    yaw_candidates: int = 8
    coarse_starts: int = 3
    max_normal_deg: float = 30.0
    probe_points: int = 2000
    probe_iterations: int = 10
    fine_schedule: tuple = ((4000, 4.0), (10000, 1.0), (30000, 0.25), (60000, 0.08))
    fine_iterations: int = 30
    stage_tol: float = 1e-4
    final_tol: float = 1e-5
    final_kernel_sigma: float = 5.0
    max_distance: float = 2.0
    min_fitness: float = 0.6
    min_overlap: float = 0.5
    min_inliers: float = 0.5
    inlier_sigma: float = 5.0
    inlier_floor: float = 0.01
    max_rmse_sigma: float = 4.0
    duel_schedule: tuple = ((4000, 4.0), (10000, 1.0), (10000, 0.25))
    duel_points: int = 10000
    ambiguity_margin: float = 0.01
    distinct_deg: float = 2.0
    distinct_mm: float = 2.0
    sigma_floor: float = 0.001
    eps_sigma: float = 5.0
    prior_offset: float = 0.02
    prior_offset_sigma: float = 3.0
    prior_slope: float = 0.002
    section_form_tol: float = 0.05
    section_rmse_factor: float = 3.0
    section_family_rms: float = 0.1
    section_min_points: int = 6
    min_burr_points: int = 4
    min_segment_points: int = 20
    link_pitch: float = 2.5
    link_eps: float = 0.5
    segment_jump: float = 1.0
    segment_piece: float = 0.2
    segment_slope_deg: float = 80.0
    segment_jump_min: float = 0.1
    segment_erode_mm: float = 2.0
    patch_angle_deg: float = 30.0
    reference_knn: int = 8
    support_pitch: float = 1.5


DEFAULT = Settings()
