# Region plan for the real SICK scan data/sick/StripGroove_image_9.json (550 profiles x 648 rows,
# 0.101 mm pitch): a block whose top face is at z ~ 75 mm with a ~7 mm wide, ~12.5 mm deep groove at
# x ~ 6..13.5 mm. The groove walls are in the laser's shadow (dropouts), so the three visible faces
# are fitted separately; the strips at the walls (x 5.0..6.9 and 13.2..14.0, where the groove edge
# drifts by ~0.7 mm along the scan) belong to no region.
name: stripgroove
notes: left face / groove floor / right face, one line each; sensor looking down from above.
defaults:
  sensor: [0.0, 250.0]
  tool_radius: 3.0
  eps: auto
regions:
  - {name: left_face, x_min: -23.0, x_max: 5.0, model: line}
  - {name: groove_floor, x_min: 6.9, x_max: 13.2, model: line}
  - {name: right_face, x_min: 14.0, x_max: 23.0, model: line}
