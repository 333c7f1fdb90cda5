# dim-corridor: the tiny building under a dim camera (issue 10, part 3); frames
# like a dark real video: the 1st-99th percentile spread of a frame is 11-25 gray levels.
name: dim-corridor
description: >-
  The tiny room and corridor filmed by a dim camera: gray levels ten times
  smaller (brightness 0.1), sensor noise 1 gray level, slow exposure drift.
ceiling_height: 2.6        # metres above the floor, the whole site
camera:
  height: 0.15             # camera above the floor: T_z = 2.45 m
  fov_deg: 100
spaces:
  - name: room
    kind: room
    rect: [0.0, 0.0, 4.0, 3.0]
    ceiling: {texture: brick, tint: [1.0, 0.96, 0.9], tile: 2.0}
    walls: {texture: coffee, tint: [0.9, 0.85, 0.8], tile: 1.5}
    ceiling_objects:
      - {model: square_lamp, at: [1.2, 1.5]}
      - {model: square_lamp, at: [2.8, 1.5]}
      - {model: ac_outlet, at: [2.0, 0.7]}
      - {model: smoke_detector, at: [2.0, 2.3]}
    windows:
      - {at: [2.0, 3.0], width: 1.4, bottom: 0.9, top: 2.2}
    furniture:
      - {kind: cupboard, box: [0.05, 2.45, 1.25, 2.95], height: 1.9, surface: {texture: camera, tint: 0.8}}
  - name: corridor
    kind: corridor
    rect: [4.0, 0.8, 7.0, 2.4]
    ceiling: {texture: gravel, tint: [0.95, 0.95, 1.0], tile: 1.5}
    walls: {texture: grass, tint: [0.85, 0.9, 0.85], tile: 1.0}
    ceiling_objects:
      - {model: lamp_panel, at: [5.5, 1.6], angle_deg: 90}
      - {model: smoke_detector, at: [6.5, 1.6]}
    doors:
      - {at: [7.0, 1.6], width: 0.9, top: 2.0}
doorways:
  - {between: [room, corridor], at: [4.0, 1.6], width: 0.9, height: 2.05}
runs:
  study:
    fps: 3
    nuisances: {brightness: 0.1, noise_sigma: 1.0, exposure_drift: 0.05}
    speed: 0.3
    start: [1.0, 1.2, 0]
    path:
      - goto: [3.0, 1.2]
      - goto: [3.7, 1.6]
      - goto: [6.0, 1.6]
      - turn: 180
      - goto: [5.0, 1.6]
  localize:
    fps: 3
    nuisances: {brightness: 0.1, noise_sigma: 1.0, exposure_drift: 0.05}
    speed: 0.3
    start: [6.2, 1.8, 180]
    path:
      - goto: [4.5, 1.7]
      - goto: [3.2, 1.9]
      - goto: [1.8, 1.0]
      - turn: -90
