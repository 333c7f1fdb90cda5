# twin-rooms: two rooms with IDENTICAL ceilings on one corridor.
# roomA and roomB are the same 6 m x 5 m office 12 m apart: the same ceiling laid
# from each room's own corner (anchor: corner, so the same texture phase), the
# same lamps, AC outlet and detectors at the same places, the same walls, window,
# cupboard and door to the corridor. Only the corridor seen through the door and
# the third room (a different office) tell them apart. The localize run visits
# both and is kidnapped from roomA to the same spot of roomB.
name: twin-rooms
description: >-
  Two identical 6 m x 5 m offices (same ceiling phase, lamps, walls) 12 m apart
  on a 24 m corridor, and a different office; a kidnap from one twin to the other.
ceiling_height: 2.6
camera:
  height: 0.15
  fov_deg: 100
spaces:
  - name: roomA
    kind: room
    rect: [3.0, 2.0, 9.0, 7.0]
    ceiling: {texture: brick, tint: [1.0, 0.97, 0.92], tile: 2.0, anchor: corner}
    walls: {texture: coffee, tint: [0.92, 0.88, 0.82], tile: 1.6, anchor: corner}
    ceiling_objects:
      - {model: square_lamp, at: [4.5, 3.5]}
      - {model: square_lamp, at: [7.5, 3.5]}
      - {model: square_lamp, at: [4.5, 5.7]}
      - {model: square_lamp, at: [7.5, 5.7]}
      - {model: ac_outlet, at: [6.0, 4.6], angle_deg: 10}
      - {model: smoke_detector, at: [6.0, 6.4]}
      - {model: sprinkler, at: [3.7, 4.6]}
    windows:
      - {at: [6.0, 7.0], width: 1.6, bottom: 0.9, top: 2.2}
    furniture:
      - {kind: cupboard, box: [8.45, 4.0, 8.95, 6.0], height: 1.9, surface: {texture: camera, tint: 0.85, anchor: corner}}
  - name: roomB
    kind: room
    rect: [15.0, 2.0, 21.0, 7.0]
    ceiling: {texture: brick, tint: [1.0, 0.97, 0.92], tile: 2.0, anchor: corner}
    walls: {texture: coffee, tint: [0.92, 0.88, 0.82], tile: 1.6, anchor: corner}
    ceiling_objects:
      - {model: square_lamp, at: [16.5, 3.5]}
      - {model: square_lamp, at: [19.5, 3.5]}
      - {model: square_lamp, at: [16.5, 5.7]}
      - {model: square_lamp, at: [19.5, 5.7]}
      - {model: ac_outlet, at: [18.0, 4.6], angle_deg: 10}
      - {model: smoke_detector, at: [18.0, 6.4]}
      - {model: sprinkler, at: [15.7, 4.6]}
    windows:
      - {at: [18.0, 7.0], width: 1.6, bottom: 0.9, top: 2.2}
    furniture:
      - {kind: cupboard, box: [20.45, 4.0, 20.95, 6.0], height: 1.9, surface: {texture: camera, tint: 0.85, anchor: corner}}
  - name: office
    kind: room
    rect: [9.0, 2.0, 15.0, 7.0]
    ceiling: {texture: grass, tint: [0.95, 1.0, 0.95], tile: 1.5}
    walls: {texture: rocket, tint: [0.8, 0.85, 0.95], tile: 1.8}
    ceiling_objects:
      - {model: lamp_panel, at: [12.0, 3.6]}
      - {model: lamp_panel, at: [12.0, 5.6]}
      - {model: smoke_detector, at: [10.2, 4.6]}
    windows:
      - {at: [12.0, 7.0], width: 1.6, bottom: 0.9, top: 2.2}
  - name: corridor
    kind: corridor
    rect: [0.0, 0.0, 24.0, 2.0]
    ceiling: {texture: gravel, tint: [0.95, 0.95, 1.0], tile: 1.5}
    walls: {texture: page, tint: [0.9, 0.9, 0.85], tile: 1.2}
    ceiling_objects:
      - {model: lamp_panel, at: [2.0, 1.0], angle_deg: 90}
      - {model: lamp_panel, at: [6.0, 1.0], angle_deg: 90}
      - {model: lamp_panel, at: [10.5, 1.0], angle_deg: 90}
      - {model: lamp_panel, at: [14.0, 1.0], angle_deg: 90}
      - {model: lamp_panel, at: [18.0, 1.0], angle_deg: 90}
      - {model: lamp_panel, at: [22.0, 1.0], angle_deg: 90}
      - {model: smoke_detector, at: [12.0, 1.0]}
    doors:
      - {at: [24.0, 1.0], width: 0.9}
      - {at: [5.0, 0.0], width: 0.9}
    windows:
      - {at: [0.0, 1.0], width: 1.2, bottom: 1.0, top: 2.1}
doorways:
  - {between: [roomA, corridor], at: [6.0, 2.0], width: 0.9, height: 2.05}
  - {between: [office, corridor], at: [12.0, 2.0], width: 0.9, height: 2.05}
  - {between: [roomB, corridor], at: [18.0, 2.0], width: 0.9, height: 2.05}
runs:
  # The corridor end to end, each twin and the office swept.
  study:
    fps: 3
    speed: 0.25
    turn_rate_deg: 30
    start: [0.8, 1.0, 0]
    nuisances: {noise_sigma: 1.5, exposure_drift: 0.04, motion_blur_s: 0.02}
    path:
      - goto: [6.0, 1.0]
      - goto: [6.0, 2.6]
      - coverage: roomA
        spacing: 0.5
        margin: 0.5
      - goto: [6.0, 2.6]
      - goto: [6.0, 1.0]
      - goto: [12.0, 1.0]
      - goto: [12.0, 2.6]
      - coverage: office
        spacing: 0.6
        margin: 0.6
      - goto: [12.0, 2.6]
      - goto: [12.0, 1.0]
      - goto: [18.0, 1.0]
      - goto: [18.0, 2.6]
      - coverage: roomB
        spacing: 0.5
        margin: 0.5
      - goto: [18.0, 2.6]
      - goto: [18.0, 1.0]
      - goto: [23.2, 1.0]
  # Into roomA, a loop, kidnapped to the same spot of roomB, the same loop there, out.
  localize:
    fps: 3
    speed: 0.25
    turn_rate_deg: 30
    start: [1.0, 1.2, 0]
    nuisances: {noise_sigma: 1.5, exposure_drift: 0.04, motion_blur_s: 0.02}
    path:
      - goto: [6.0, 1.2]
      - goto: [6.0, 3.0]
      - goto: [4.2, 4.5]
      - goto: [7.6, 5.4]
      - kidnap: [19.6, 5.4, 14.83]
        carry: 4
      - goto: [16.2, 4.5]
      - goto: [18.0, 3.0]
      - goto: [18.0, 1.2]
      - goto: [23.0, 1.4]
