# Region plan for the simulated bicycle-fork case (deburr_lab.fork.fork_case, scanned with the
# LJ-X8080 sensor model by deburr_lab.fork.scan_case): each profile is a section of the superellipse
# blade (p = 3.5) in the section frame - x across the parting line, z towards the sensor, which
# sits 41 mm above the parting line. The die-casting flash (0.3-0.9 mm high, ~0.5 mm wide) runs
# along the parting line at x = 0.
# Crest |x| < 4 mm: poly4, the paper's model for the fork (matches the section to ~1.5 um there).
# Flanks: poly3, the lowest order that leaves them clean - with poly2, 84 and 127 of the 289
# sections show spurious 8-12 um "burrs" on the left and right flanks; with poly3 none (scan and
# fit seeded 0; the same with the report seed 20221: 258 of 258 flash sections found, no false alarm).
name: fork
notes: bicycle fork blade section, flash on the parting line; crest poly4, flanks poly3.
defaults:
  sensor: [0.0, 41.0]
  tool_radius: 3.0
  eps: auto
regions:
  - {name: left_flank, x_min: -10.0, x_max: -4.0, model: poly3, min_points: 50}
  - {name: parting_line, x_min: -4.0, x_max: 4.0, model: poly4}
  - {name: right_flank, x_min: 4.0, x_max: 10.0, model: poly3, min_points: 50}
