# paper-site-tilted: paper-site seen by a real camera: tilted 4 deg, barrel distortion.
# The building and its runs are paper-site's (the same frames but for the camera).
# paper-site: the experiment site of Cao et al. (2017), section 4.1.
# Two rooms of 20 m^2 at the far ends of two 11 m corridors (L-shaped), the
# rooms about 13 m apart. Both rooms carry the SAME lamp and AC-outlet models in
# the same pattern (the "similar objects" interference of the paper) and the
# same kind of ceiling tiles, but their walls and furniture differ.
name: paper-site-tilted
description: >-
  paper-site with the camera tilted 4 deg (azimuth 30) and barrel distortion k1 -0.2, k2 0.03.
  Two 20 m^2 rooms and two 11 m corridors (room1 - corridor1 - corridor2 - room2),
  identical lamps and AC outlets in both rooms, different walls and furniture.
ceiling_height: 2.6
camera:
  height: 0.15
  fov_deg: 100
  # a mount 4 deg off level and a barrel lens (OpenCV's model). k1 = -0.2 alone cannot be a
  # 100 deg lens: r (1 - 0.2 r^2) stops growing at r = 1.29, short of the image corner
  # (r = 1.49), so the image would fold over; k2 = 0.03 keeps it monotone
  tilt_deg: 4
  tilt_azimuth_deg: 30
  k1: -0.2
  k2: 0.03
spaces:
  - name: room1
    kind: room
    rect: [-5.0, -1.0, 0.0, 3.0]
    ceiling: {texture: brick, tint: [1.0, 0.97, 0.92], tile: 2.0}
    walls: {texture: coffee, tint: [0.95, 0.9, 0.8], tile: 1.6}
    ceiling_objects:
      - {model: square_lamp, at: [-3.7, 0.0]}
      - {model: square_lamp, at: [-1.3, 0.0]}
      - {model: square_lamp, at: [-3.7, 2.0]}
      - {model: square_lamp, at: [-1.3, 2.0]}
      - {model: ac_outlet, at: [-2.5, 1.0]}
      - {model: smoke_detector, at: [-2.5, 2.4]}
      - {model: sprinkler, at: [-4.3, 1.0]}
    windows:
      - {at: [-5.0, 1.0], width: 1.6, bottom: 0.9, top: 2.2}
    furniture:
      - {kind: cupboard, box: [-4.9, 2.45, -3.5, 2.95], height: 1.9, surface: {texture: camera, tint: 0.85}}
      - {kind: shelf, box: [-4.95, -0.9, -4.55, 0.4], height: 1.8, surface: {texture: text, tint: [0.9, 0.8, 0.7]}}
  - name: corridor1
    kind: corridor
    rect: [0.0, 0.0, 11.0, 2.0]
    ceiling: {texture: gravel, tint: [0.95, 0.95, 1.0], tile: 1.5}
    walls: {texture: page, tint: [0.9, 0.9, 0.85], tile: 1.2}
    ceiling_objects:
      - {model: lamp_panel, at: [1.5, 1.0], angle_deg: 90}
      - {model: lamp_panel, at: [4.0, 1.0], angle_deg: 90}
      - {model: lamp_panel, at: [6.5, 1.0], angle_deg: 90}
      - {model: lamp_panel, at: [9.0, 1.0], angle_deg: 90}
      - {model: smoke_detector, at: [5.25, 1.0]}
    doors:
      - {at: [5.0, 0.0], width: 0.9}
      - {at: [8.0, 2.0], width: 0.9}
    windows:
      - {at: [2.5, 2.0], width: 1.2, bottom: 1.0, top: 2.1}
  - name: corridor2
    kind: corridor
    rect: [11.0, -4.0, 12.8, 7.0]
    ceiling: {texture: moon, tint: [1.0, 1.0, 0.95], tile: 1.8, contrast: 1.6}
    walls: {texture: grass, tint: [0.85, 0.9, 0.85], tile: 1.0}
    ceiling_objects:
      - {model: lamp_panel, at: [11.9, -2.5]}
      - {model: lamp_panel, at: [11.9, 0.0]}
      - {model: lamp_panel, at: [11.9, 2.5]}
      - {model: lamp_panel, at: [11.9, 5.0]}
      - {model: smoke_detector, at: [11.9, -1.25]}
    doors:
      - {at: [12.8, -2.0], width: 0.9}
      - {at: [11.0, 5.0], width: 0.9}
  - name: room2
    kind: room
    rect: [12.8, 0.0, 16.8, 5.0]
    ceiling: {texture: brick, tint: [0.97, 0.97, 1.0], tile: 2.0}
    walls: {texture: rocket, tint: [0.8, 0.85, 0.95], tile: 1.8}
    ceiling_objects:
      - {model: square_lamp, at: [13.8, 1.3]}
      - {model: square_lamp, at: [15.8, 1.3]}
      - {model: square_lamp, at: [13.8, 3.7]}
      - {model: square_lamp, at: [15.8, 3.7]}
      - {model: ac_outlet, at: [14.8, 2.5]}
      - {model: smoke_detector, at: [16.2, 2.5]}
      - {model: sprinkler, at: [14.8, 4.3]}
    windows:
      - {at: [16.8, 3.6], width: 1.6, bottom: 0.9, top: 2.2}
      - {at: [14.8, 5.0], width: 1.2, bottom: 1.0, top: 2.2}
    furniture:
      - {kind: shelf, box: [16.35, 0.3, 16.75, 2.1], height: 2.0, surface: {texture: coins, tint: [0.8, 0.85, 0.9]}}
      - {kind: box, box: [12.9, 3.9, 13.5, 4.9], height: 1.1, surface: {texture: chelsea, tint: 0.9}}
      - {kind: cupboard, box: [14.2, 0.05, 15.6, 0.55], height: 2.1, surface: {texture: astronaut, tint: 0.8}}
doorways:
  - {between: [room1, corridor1], at: [0.0, 1.0], width: 0.9, height: 2.05}
  - {between: [corridor1, corridor2], at: [11.0, 1.0], width: 2.0, height: 2.3}
  - {between: [corridor2, room2], at: [12.8, 2.5], width: 0.9, height: 2.05}
runs:
  # The study video: every room swept, both corridors driven end to end and back.
  study:
    fps: 3
    speed: 0.24
    turn_rate_deg: 30
    start: [-0.6, 1.0, 180]
    nuisances: {noise_sigma: 1.5, exposure_drift: 0.04, motion_blur_s: 0.02}
    path:
      - coverage: room1
        spacing: 0.5
        margin: 0.5
      - goto: [-0.6, 1.0]
      - goto: [1.0, 1.0]
      - goto: [10.0, 1.0]
      - goto: [11.9, 1.0]
      - goto: [11.9, -3.4]
      - goto: [11.9, 2.5]
      - goto: [13.4, 2.5]
      - coverage: room2
        spacing: 0.5
        margin: 0.5
        along: y
      - goto: [13.4, 2.5]
      - goto: [11.9, 2.5]
      - goto: [11.9, 6.4]
      - goto: [11.9, 1.0]
      - goto: [10.0, 1.0]
      - goto: [0.6, 1.0]
  # A separate localization run along other lines through the same site.
  localize:
    fps: 3
    speed: 0.25
    turn_rate_deg: 30
    start: [11.6, 6.2, -90]
    nuisances: {noise_sigma: 1.5, exposure_drift: 0.04, motion_blur_s: 0.02}
    path:
      - goto: [11.6, 2.8]
      - goto: [13.6, 2.8]
      - goto: [16.0, 4.5]
      - goto: [16.0, 2.6]
      - goto: [13.4, 1.0]
      - goto: [13.4, 2.3]
      - goto: [12.2, 2.3]
      - goto: [12.2, 0.6]
      - goto: [9.0, 1.4]
      - goto: [3.0, 0.6]
      - goto: [0.3, 1.1]
      - goto: [-1.0, 1.1]
      - goto: [-4.0, 0.8]
      - goto: [-3.0, 2.2]
      - goto: [-1.2, -0.4]
      - turn: 120
      - pause: 2
