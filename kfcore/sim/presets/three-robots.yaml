# three-robots: one building mapped by three robots (issue #11, seed 001's several robots).
# Three different rooms on one 22 m corridor. Each robot sweeps one room and drives
# its stretch of the corridor out and back; the robots' stretches overlap only in the
# corridor (robot1 and robot2 between x = 7 and 12.5, robot2 and robot3 between
# x = 13 and 18), so only the corridor can join their maps. A separate localization
# run crosses the whole building, through parts of all three maps. The corridor's
# ceiling texture repeats only every 3.2 m and carries objects at irregular places,
# so that a shifted copy of it does not look the same. No ceiling here is laid like a
# ceiling of another preset (texture, tile and place), so that a map of another
# building (twin-rooms, paper-site) cannot look like a part of this one.
name: three-robots
description: >-
  Three different rooms on a 22 m corridor, mapped by three robots (runs robot1,
  robot2, robot3) whose paths overlap only in the corridor; a localize run through all.
ceiling_height: 2.6
camera:
  height: 0.15
  fov_deg: 100
spaces:
  - name: roomA
    kind: room
    rect: [1.0, 2.0, 6.0, 6.0]
    ceiling: {texture: brick, tint: [0.98, 0.95, 0.9], tile: 2.3}
    walls: {texture: coffee, tint: [0.92, 0.88, 0.82], tile: 1.6}
    ceiling_objects:
      - {model: square_lamp, at: [2.4, 3.2]}
      - {model: square_lamp, at: [4.6, 4.8]}
      - {model: ac_outlet, at: [3.5, 4.0], angle_deg: 20}
      - {model: smoke_detector, at: [5.2, 2.8]}
    windows:
      - {at: [3.5, 6.0], width: 1.6, bottom: 0.9, top: 2.2}
    furniture:
      - {kind: cupboard, box: [1.05, 5.4, 2.5, 5.95], height: 1.9, surface: {texture: camera, tint: 0.85}}
  - name: roomB
    kind: room
    rect: [8.5, 2.0, 13.5, 6.0]
    ceiling: {texture: grass, tint: [0.93, 1.0, 0.96], tile: 1.7}
    walls: {texture: rocket, tint: [0.8, 0.85, 0.95], tile: 1.8}
    ceiling_objects:
      - {model: lamp_panel, at: [10.0, 3.5]}
      - {model: lamp_panel, at: [12.0, 4.5], angle_deg: 30}
      - {model: smoke_detector, at: [11.0, 5.4]}
      - {model: sprinkler, at: [9.2, 5.0]}
    windows:
      - {at: [11.0, 6.0], width: 1.6, bottom: 0.9, top: 2.2}
    furniture:
      - {kind: shelf, box: [13.05, 3.0, 13.45, 5.0], height: 1.8, surface: {texture: coins, tint: [0.8, 0.85, 0.9]}}
  - name: roomC
    kind: room
    rect: [16.0, 2.0, 21.0, 6.0]
    ceiling: {texture: text, tint: [1.0, 0.98, 0.95], tile: 1.35}
    walls: {texture: chelsea, tint: 0.9, tile: 1.5}
    ceiling_objects:
      - {model: square_lamp, at: [17.3, 4.6]}
      - {model: ac_outlet, at: [19.6, 3.4]}
      - {model: smoke_detector, at: [18.5, 5.5]}
    windows:
      - {at: [21.0, 4.0], width: 1.4, bottom: 0.9, top: 2.2}
    furniture:
      - {kind: box, box: [20.2, 5.1, 20.9, 5.9], height: 1.1, surface: {texture: astronaut, tint: 0.9}}
  - name: corridor
    kind: corridor
    rect: [0.0, 0.0, 22.0, 2.0]
    ceiling: {texture: moon, tint: [1.0, 1.0, 0.95], tile: 3.2, contrast: 1.6}
    walls: {texture: page, tint: [0.9, 0.9, 0.85], tile: 1.2}
    ceiling_objects:
      - {model: lamp_panel, at: [2.0, 1.0], angle_deg: 90}
      - {model: ac_outlet, at: [4.4, 1.3], angle_deg: 15}
      - {model: lamp_panel, at: [6.8, 1.0], angle_deg: 90}
      - {model: sprinkler, at: [8.1, 0.5]}
      - {model: smoke_detector, at: [9.3, 0.6]}
      - {model: lamp_panel, at: [11.5, 1.0], angle_deg: 90}
      - {model: ac_outlet, at: [13.3, 0.7], angle_deg: 40}
      - {model: sprinkler, at: [14.2, 1.4]}
      - {model: lamp_panel, at: [16.0, 1.0], angle_deg: 90}
      - {model: square_lamp, at: [17.9, 1.1], angle_deg: 10}
      - {model: smoke_detector, at: [19.7, 1.3]}
      - {model: sprinkler, at: [21.0, 0.6]}
    doors:
      - {at: [22.0, 1.0], width: 0.9}
    windows:
      - {at: [0.0, 1.0], width: 1.2, bottom: 1.0, top: 2.1}
doorways:
  - {between: [roomA, corridor], at: [3.5, 2.0], width: 0.9, height: 2.05}
  - {between: [roomB, corridor], at: [11.0, 2.0], width: 0.9, height: 2.05}
  - {between: [roomC, corridor], at: [18.5, 2.0], width: 0.9, height: 2.05}
runs:
  # Robot 1: roomA swept, the corridor driven east to x = 12.5 and back to 7.
  robot1:
    fps: 3
    speed: 0.3
    turn_rate_deg: 30
    start: [1.8, 2.8, 0]
    nuisances: {noise_sigma: 1.5, exposure_drift: 0.04, motion_blur_s: 0.02}
    path:
      - coverage: roomA
        spacing: 0.8
        margin: 0.6
      - goto: [3.5, 2.6]
      - goto: [3.5, 1.0]
      - goto: [12.5, 0.9]
      - goto: [7.0, 1.2]
  # Robot 2: from x = 7 in the corridor, roomB swept, east to x = 18 and back to 13.
  robot2:
    fps: 3
    speed: 0.3
    turn_rate_deg: 30
    start: [7.0, 1.0, 0]
    nuisances: {noise_sigma: 1.5, exposure_drift: 0.04, motion_blur_s: 0.02}
    path:
      - goto: [11.0, 1.0]
      - goto: [11.0, 2.6]
      - coverage: roomB
        spacing: 0.8
        margin: 0.6
      - goto: [11.0, 2.6]
      - goto: [11.0, 1.0]
      - goto: [18.0, 0.9]
      - goto: [13.0, 1.2]
  # Robot 3: from x = 13 in the corridor, roomC swept, east to the end and back to 14.
  robot3:
    fps: 3
    speed: 0.3
    turn_rate_deg: 30
    start: [13.0, 1.0, 0]
    nuisances: {noise_sigma: 1.5, exposure_drift: 0.04, motion_blur_s: 0.02}
    path:
      - goto: [18.5, 1.0]
      - goto: [18.5, 2.6]
      - coverage: roomC
        spacing: 0.8
        margin: 0.6
      - goto: [18.5, 2.6]
      - goto: [18.5, 1.0]
      - goto: [21.2, 0.9]
      - goto: [14.0, 1.2]
  # Through the whole building: roomA, the corridor, into roomB, the corridor, roomC.
  localize:
    fps: 3
    speed: 0.3
    turn_rate_deg: 30
    start: [2.2, 4.5, -45]
    nuisances: {noise_sigma: 1.5, exposure_drift: 0.04, motion_blur_s: 0.02}
    path:
      - goto: [3.4, 3.0]
      - goto: [3.4, 1.2]
      - goto: [10.8, 1.3]
      - goto: [10.8, 3.2]
      - goto: [12.2, 4.6]
      - goto: [11.2, 2.4]
      - goto: [11.2, 0.8]
      - goto: [18.3, 0.8]
      - goto: [18.3, 3.0]
      - goto: [19.8, 4.6]
