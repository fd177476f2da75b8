# Region plan for the real SICK scan data/sick/StripGroove_image_9.json (550 profiles x 648 rows,
# 0.101 mm pitch): a block whose top face is at z ~ 75 mm with a ~7 mm wide, ~12.5 mm deep groove at
# x ~ 6..13.5 mm. The groove walls are in the laser's shadow (dropouts), so the three visible faces
# are fitted separately. Rows at the groove edges (x 4.0..6.9 and 13.2..14.0: the rounded edge of
# the left face and the groove edge, which drifts by ~0.7 mm along the scan) belong to no region.
# The left face is bowed by ~0.4 mm over its 27 mm: fitted with a line it leaves a systematic
# residual pattern and 124 of 490 full profiles "have burrs"; with poly2 only 15 (explorer,
# notebooks/07-scan-explorer.py). min_points skips the ragged first and last scan lines.
name: stripgroove
notes: left face poly2, groove floor and right face lines; sensor looking down from above.
defaults:
  sensor: [0.0, 250.0]
  tool_radius: 3.0
  eps: auto
regions:
  - {name: left_face, x_min: -22.5, x_max: 4.0, model: poly2, min_points: 150}
  - {name: groove_floor, x_min: 6.9, x_max: 13.2, model: line, min_points: 40}
  - {name: right_face, x_min: 14.0, x_max: 22.5, model: line, min_points: 50}
