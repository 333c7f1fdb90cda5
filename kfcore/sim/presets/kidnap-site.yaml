# kidnap-site: the kidnap test of Cao et al. (2017), section 4.2.
# Two adjoining rooms of 20 m^2 and 10 m^2 and a 5 m corridor. The localize
# run is kidnapped eight times (lifted and put down 2-3 m away), some kidnaps
# taking the robot between a room and the corridor or between the rooms.
name: kidnap-site
description: >-
  Rooms of 20 m^2 (roomA) and 10 m^2 (roomB) and a 5 m corridor; the localize
  run has eight kidnaps of 2-3 m.
ceiling_height: 2.6
camera:
  height: 0.15
  fov_deg: 100
spaces:
  - name: roomA
    kind: room
    rect: [0.0, 0.0, 5.0, 4.0]
    ceiling: {texture: brick, tint: [1.0, 0.97, 0.92], tile: 2.0}
    walls: {texture: coffee, tint: [0.95, 0.9, 0.8], tile: 1.6}
    ceiling_objects:
      - {model: square_lamp, at: [1.3, 1.0]}
      - {model: square_lamp, at: [3.7, 1.0]}
      - {model: square_lamp, at: [1.3, 3.0]}
      - {model: square_lamp, at: [3.7, 3.0]}
      - {model: ac_outlet, at: [2.5, 2.0]}
      - {model: smoke_detector, at: [2.5, 3.4]}
    windows:
      - {at: [2.5, 0.0], width: 1.6, bottom: 0.9, top: 2.2}
    furniture:
      - {kind: cupboard, box: [0.05, 0.05, 1.4, 0.55], height: 1.9, surface: {texture: camera, tint: 0.85}}
  - name: roomB
    kind: room
    rect: [0.0, 4.0, 2.5, 8.0]
    ceiling: {texture: grass, tint: [0.95, 1.0, 0.95], tile: 1.5}
    walls: {texture: rocket, tint: [0.8, 0.85, 0.95], tile: 1.8}
    ceiling_objects:
      - {model: square_lamp, at: [1.25, 5.2]}
      - {model: square_lamp, at: [1.25, 6.8]}
      - {model: ac_outlet, at: [0.6, 6.0]}
      - {model: smoke_detector, at: [1.9, 6.0]}
    windows:
      - {at: [0.0, 6.0], width: 1.4, bottom: 0.9, top: 2.2}
    furniture:
      - {kind: shelf, box: [2.05, 5.5, 2.45, 7.5], height: 1.8, surface: {texture: coins, tint: [0.8, 0.85, 0.9]}}
  - name: corridor
    kind: corridor
    rect: [5.0, 1.1, 10.0, 2.9]
    ceiling: {texture: gravel, tint: [0.95, 0.95, 1.0], tile: 1.5}
    walls: {texture: page, tint: [0.9, 0.9, 0.85], tile: 1.2}
    ceiling_objects:
      - {model: lamp_panel, at: [6.2, 2.0], angle_deg: 90}
      - {model: lamp_panel, at: [8.7, 2.0], angle_deg: 90}
      - {model: smoke_detector, at: [7.5, 2.0]}
    doors:
      - {at: [10.0, 2.0], width: 0.9}
      - {at: [7.5, 1.1], width: 0.9}
doorways:
  - {between: [roomA, roomB], at: [1.25, 4.0], width: 0.9, height: 2.05}
  - {between: [roomA, corridor], at: [5.0, 2.0], width: 0.9, height: 2.05}
runs:
  study:
    fps: 3
    speed: 0.25
    turn_rate_deg: 30
    start: [4.4, 2.0, 180]
    nuisances: {noise_sigma: 1.5, exposure_drift: 0.04, motion_blur_s: 0.02}
    path:
      - coverage: roomA
        spacing: 0.5
        margin: 0.5
      - goto: [1.25, 3.5]
      - goto: [1.25, 4.6]
      - coverage: roomB
        spacing: 0.5
        margin: 0.5
        along: y
      - goto: [1.25, 4.6]
      - goto: [1.25, 3.5]
      - goto: [4.4, 2.0]
      - goto: [9.5, 2.0]
      - turn: 180
      - goto: [5.6, 2.0]
  # Eight kidnaps of 2-3 m; carried frames are skipped, the first frame after
  # each put-down has kidnapped = 1.
  localize:
    fps: 3
    speed: 0.25
    turn_rate_deg: 30
    start: [3.0, 2.0, 0]
    nuisances: {noise_sigma: 1.5, exposure_drift: 0.04, motion_blur_s: 0.02}
    path:
      - goto: [4.0, 2.5]
      - kidnap: [6.5, 2.0, 0]        # roomA -> corridor
        carry: 3
      - goto: [8.0, 2.0]
      - kidnap: [5.6, 2.4, 90]       # corridor -> corridor
        carry: 3
      - goto: [4.5, 2.0]
      - kidnap: [2.0, 1.0, 45]       # roomA -> roomA
        carry: 3
      - goto: [2.5, 2.5]
      - kidnap: [1.5, 5.0, 90]       # roomA -> roomB
        carry: 3
      - goto: [1.5, 6.5]
      - kidnap: [2.2, 3.8, -45]      # roomB -> roomA
        carry: 3
      - goto: [3.5, 3.0]
      - kidnap: [6.0, 1.8, 0]        # roomA -> corridor
        carry: 3
      - goto: [7.5, 1.8]
      - kidnap: [4.6, 1.2, 180]      # corridor -> roomA
        carry: 3
      - goto: [3.0, 1.2]
      - kidnap: [0.8, 2.5, 90]       # roomA -> roomA
        carry: 3
      - goto: [0.8, 3.3]
