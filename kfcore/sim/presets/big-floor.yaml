# big-floor: a whole floor: 8 rooms on 3 corridors, rooms of three ceiling heights.
# Two 36 m corridors (south, north) joined by a 12 m spine; four 9 m x 5 m rooms
# off each corridor. The rooms' ceilings are 2.4, 2.8 or 3.2 m high (the corridors
# 2.8 m, the site default, so the camera's T_z is 2.65 m): under a 2.4 m ceiling
# the image moves 1.18 times faster than the camera model thinks, under 3.2 m
# 0.87 times as fast. The same ceiling designs come back at other heights (brick
# in s1 at 2.4 m and n1 at 3.2 m, gravel in s2 and n3). The study run sweeps every
# room: about 8,000 frames.
name: big-floor
description: >-
  8 rooms (ceilings 2.4 / 2.8 / 3.2 m) and 3 corridors; a study run of about
  8,000 frames sweeping every room.
ceiling_height: 2.8
camera:
  height: 0.15
  fov_deg: 100
spaces:
  - name: s1
    kind: room
    rect: [0, -5, 9, 0]
    ceiling_height: 2.4
    ceiling: {texture: brick, tint: [1.0, 0.97, 0.92], tile: 2.0}
    walls: {texture: coffee, tint: [0.92, 0.88, 0.82], tile: 1.6}
    ceiling_objects:
      - {model: square_lamp, at: [2.0, -3.7]}
      - {model: square_lamp, at: [2.0, -1.3]}
      - {model: square_lamp, at: [4.5, -3.7]}
      - {model: square_lamp, at: [4.5, -1.3]}
      - {model: square_lamp, at: [7.0, -3.7]}
      - {model: square_lamp, at: [7.0, -1.3]}
      - {model: ac_outlet, at: [3.25, -2.5], angle_deg: 15}
      - {model: smoke_detector, at: [5.75, -2.1]}
    windows:
      - {at: [2.5, -5], width: 1.6, bottom: 0.9, top: 2.2}
      - {at: [6.5, -5], width: 1.6, bottom: 0.9, top: 2.2}
  - name: s2
    kind: room
    rect: [9, -5, 18, 0]
    ceiling_height: 2.8
    ceiling: {texture: gravel, tint: [0.96, 0.96, 1.0], tile: 1.5}
    walls: {texture: rocket, tint: [0.8, 0.85, 0.95], tile: 1.8}
    ceiling_objects:
      - {model: square_lamp, at: [11.0, -3.7]}
      - {model: square_lamp, at: [11.0, -1.3]}
      - {model: square_lamp, at: [13.5, -3.7]}
      - {model: square_lamp, at: [13.5, -1.3]}
      - {model: square_lamp, at: [16.0, -3.7]}
      - {model: square_lamp, at: [16.0, -1.3]}
      - {model: ac_outlet, at: [12.25, -2.5], angle_deg: 15}
      - {model: smoke_detector, at: [14.75, -2.1]}
    windows:
      - {at: [11.5, -5], width: 1.6, bottom: 0.9, top: 2.2}
      - {at: [15.5, -5], width: 1.6, bottom: 0.9, top: 2.2}
  - name: s3
    kind: room
    rect: [18, -5, 27, 0]
    ceiling_height: 3.2
    ceiling: {texture: grass, tint: [0.95, 1.0, 0.95], tile: 1.5}
    walls: {texture: chelsea, tint: 0.85, tile: 1.5}
    ceiling_objects:
      - {model: square_lamp, at: [20.0, -3.7]}
      - {model: square_lamp, at: [20.0, -1.3]}
      - {model: square_lamp, at: [22.5, -3.7]}
      - {model: square_lamp, at: [22.5, -1.3]}
      - {model: square_lamp, at: [25.0, -3.7]}
      - {model: square_lamp, at: [25.0, -1.3]}
      - {model: ac_outlet, at: [21.25, -2.5], angle_deg: 15}
      - {model: smoke_detector, at: [23.75, -2.1]}
    windows:
      - {at: [20.5, -5], width: 1.6, bottom: 0.9, top: 2.2}
      - {at: [24.5, -5], width: 1.6, bottom: 0.9, top: 2.2}
  - name: s4
    kind: room
    rect: [27, -5, 36, 0]
    ceiling_height: 2.4
    ceiling: {texture: moon, tint: [1.0, 1.0, 0.95], tile: 1.8, contrast: 1.6}
    walls: {texture: coins, tint: [0.85, 0.85, 0.9], tile: 1.2}
    ceiling_objects:
      - {model: square_lamp, at: [29.0, -3.7]}
      - {model: square_lamp, at: [29.0, -1.3]}
      - {model: square_lamp, at: [31.5, -3.7]}
      - {model: square_lamp, at: [31.5, -1.3]}
      - {model: square_lamp, at: [34.0, -3.7]}
      - {model: square_lamp, at: [34.0, -1.3]}
      - {model: ac_outlet, at: [30.25, -2.5], angle_deg: 15}
      - {model: smoke_detector, at: [32.75, -2.1]}
    windows:
      - {at: [29.5, -5], width: 1.6, bottom: 0.9, top: 2.2}
      - {at: [33.5, -5], width: 1.6, bottom: 0.9, top: 2.2}
  - name: n1
    kind: room
    rect: [0, 16, 9, 21]
    ceiling_height: 3.2
    ceiling: {texture: brick, tint: [0.97, 0.97, 1.0], tile: 2.0}
    walls: {texture: astronaut, tint: 0.8, tile: 1.6}
    ceiling_objects:
      - {model: square_lamp, at: [2.0, 17.3]}
      - {model: square_lamp, at: [2.0, 19.7]}
      - {model: square_lamp, at: [4.5, 17.3]}
      - {model: square_lamp, at: [4.5, 19.7]}
      - {model: square_lamp, at: [7.0, 17.3]}
      - {model: square_lamp, at: [7.0, 19.7]}
      - {model: ac_outlet, at: [3.25, 18.5], angle_deg: 0}
      - {model: smoke_detector, at: [5.75, 18.9]}
    windows:
      - {at: [2.5, 21], width: 1.6, bottom: 0.9, top: 2.2}
      - {at: [6.5, 21], width: 1.6, bottom: 0.9, top: 2.2}
  - name: n2
    kind: room
    rect: [9, 16, 18, 21]
    ceiling_height: 2.8
    ceiling: {texture: text, tint: [1.0, 0.98, 0.95], tile: 1.2}
    walls: {texture: grass, tint: [0.85, 0.9, 0.85], tile: 1.0}
    ceiling_objects:
      - {model: square_lamp, at: [11.0, 17.3]}
      - {model: square_lamp, at: [11.0, 19.7]}
      - {model: square_lamp, at: [13.5, 17.3]}
      - {model: square_lamp, at: [13.5, 19.7]}
      - {model: square_lamp, at: [16.0, 17.3]}
      - {model: square_lamp, at: [16.0, 19.7]}
      - {model: ac_outlet, at: [12.25, 18.5], angle_deg: 0}
      - {model: smoke_detector, at: [14.75, 18.9]}
    windows:
      - {at: [11.5, 21], width: 1.6, bottom: 0.9, top: 2.2}
      - {at: [15.5, 21], width: 1.6, bottom: 0.9, top: 2.2}
  - name: n3
    kind: room
    rect: [18, 16, 27, 21]
    ceiling_height: 2.4
    ceiling: {texture: gravel, tint: [1.0, 0.97, 0.92], tile: 2.0}
    walls: {texture: page, tint: [0.9, 0.9, 0.85], tile: 1.2}
    ceiling_objects:
      - {model: square_lamp, at: [20.0, 17.3]}
      - {model: square_lamp, at: [20.0, 19.7]}
      - {model: square_lamp, at: [22.5, 17.3]}
      - {model: square_lamp, at: [22.5, 19.7]}
      - {model: square_lamp, at: [25.0, 17.3]}
      - {model: square_lamp, at: [25.0, 19.7]}
      - {model: ac_outlet, at: [21.25, 18.5], angle_deg: 0}
      - {model: smoke_detector, at: [23.75, 18.9]}
    windows:
      - {at: [20.5, 21], width: 1.6, bottom: 0.9, top: 2.2}
      - {at: [24.5, 21], width: 1.6, bottom: 0.9, top: 2.2}
  - name: n4
    kind: room
    rect: [27, 16, 36, 21]
    ceiling_height: 3.2
    ceiling: {texture: chelsea, tint: [1.0, 0.98, 0.96], tile: 2.5}
    walls: {texture: camera, tint: 0.8, tile: 1.6}
    ceiling_objects:
      - {model: square_lamp, at: [29.0, 17.3]}
      - {model: square_lamp, at: [29.0, 19.7]}
      - {model: square_lamp, at: [31.5, 17.3]}
      - {model: square_lamp, at: [31.5, 19.7]}
      - {model: square_lamp, at: [34.0, 17.3]}
      - {model: square_lamp, at: [34.0, 19.7]}
      - {model: ac_outlet, at: [30.25, 18.5], angle_deg: 0}
      - {model: smoke_detector, at: [32.75, 18.9]}
    windows:
      - {at: [29.5, 21], width: 1.6, bottom: 0.9, top: 2.2}
      - {at: [33.5, 21], width: 1.6, bottom: 0.9, top: 2.2}
  - name: south
    kind: corridor
    rect: [0, 0, 36, 2]
    ceiling: {texture: gravel, tint: [0.95, 0.95, 1.0], tile: 1.5}
    walls: {texture: page, tint: [0.9, 0.9, 0.85], tile: 1.2}
    ceiling_objects:
      - {model: lamp_panel, at: [2.5, 1.0], angle_deg: 90}
      - {model: lamp_panel, at: [7.0, 1.0], angle_deg: 90}
      - {model: lamp_panel, at: [11.5, 1.0], angle_deg: 90}
      - {model: lamp_panel, at: [16.0, 1.0], angle_deg: 90}
      - {model: lamp_panel, at: [20.0, 1.0], angle_deg: 90}
      - {model: lamp_panel, at: [24.5, 1.0], angle_deg: 90}
      - {model: lamp_panel, at: [29.0, 1.0], angle_deg: 90}
      - {model: lamp_panel, at: [33.5, 1.0], angle_deg: 90}
    windows:
      - {at: [0, 1.0], width: 1.2, bottom: 1.0, top: 2.1}
  - name: north
    kind: corridor
    rect: [0, 14, 36, 16]
    ceiling: {texture: moon, tint: [1.0, 1.0, 0.95], tile: 1.8, contrast: 1.6}
    walls: {texture: grass, tint: [0.85, 0.9, 0.85], tile: 1.0}
    ceiling_objects:
      - {model: lamp_panel, at: [2.5, 15.0], angle_deg: 90}
      - {model: lamp_panel, at: [7.0, 15.0], angle_deg: 90}
      - {model: lamp_panel, at: [11.5, 15.0], angle_deg: 90}
      - {model: lamp_panel, at: [16.0, 15.0], angle_deg: 90}
      - {model: lamp_panel, at: [20.0, 15.0], angle_deg: 90}
      - {model: lamp_panel, at: [24.5, 15.0], angle_deg: 90}
      - {model: lamp_panel, at: [29.0, 15.0], angle_deg: 90}
      - {model: lamp_panel, at: [33.5, 15.0], angle_deg: 90}
    doors:
      - {at: [36, 15.0], width: 0.9}
  - name: spine
    kind: corridor
    rect: [17, 2, 19, 14]
    ceiling: {texture: brick, tint: [0.9, 0.92, 1.0], tile: 1.2}
    walls: {texture: text, tint: [0.9, 0.9, 0.9], tile: 1.0}
    ceiling_objects:
      - {model: lamp_panel, at: [18.0, 5.0]}
      - {model: lamp_panel, at: [18.0, 8.0]}
      - {model: lamp_panel, at: [18.0, 11.0]}
doorways:
  - {between: [s1, south], at: [4.5, 0], width: 0.9, height: 2.05}
  - {between: [s2, south], at: [13.5, 0], width: 0.9, height: 2.05}
  - {between: [s3, south], at: [22.5, 0], width: 0.9, height: 2.05}
  - {between: [s4, south], at: [31.5, 0], width: 0.9, height: 2.05}
  - {between: [n1, north], at: [4.5, 16], width: 0.9, height: 2.05}
  - {between: [n2, north], at: [13.5, 16], width: 0.9, height: 2.05}
  - {between: [n3, north], at: [22.5, 16], width: 0.9, height: 2.05}
  - {between: [n4, north], at: [31.5, 16], width: 0.9, height: 2.05}
  - {between: [south, spine], at: [18.0, 2], width: 1.8, height: 2.3}
  - {between: [spine, north], at: [18.0, 14], width: 1.8, height: 2.3}
runs:
  # Every room swept, the corridors driven end to end.
  study:
    fps: 3
    speed: 0.27
    turn_rate_deg: 30
    start: [0.8, 1.0, 0]
    nuisances: {noise_sigma: 1.5, exposure_drift: 0.04, motion_blur_s: 0.02}
    path:
      - goto: [4.5, 1.0]
      - goto: [4.5, -0.6]
      - coverage: s1
        spacing: 0.7
        margin: 0.5
      - goto: [4.5, -0.6]
      - goto: [4.5, 1.0]
      - goto: [13.5, 1.0]
      - goto: [13.5, -0.6]
      - coverage: s2
        spacing: 0.7
        margin: 0.5
      - goto: [13.5, -0.6]
      - goto: [13.5, 1.0]
      - goto: [22.5, 1.0]
      - goto: [22.5, -0.6]
      - coverage: s3
        spacing: 0.7
        margin: 0.5
      - goto: [22.5, -0.6]
      - goto: [22.5, 1.0]
      - goto: [31.5, 1.0]
      - goto: [31.5, -0.6]
      - coverage: s4
        spacing: 0.7
        margin: 0.5
      - goto: [31.5, -0.6]
      - goto: [31.5, 1.0]
      - goto: [18.0, 1.0]
      - goto: [18.0, 15.0]
      - goto: [31.5, 15.0]
      - goto: [31.5, 16.6]
      - coverage: n4
        spacing: 0.7
        margin: 0.5
      - goto: [31.5, 16.6]
      - goto: [31.5, 15.0]
      - goto: [22.5, 15.0]
      - goto: [22.5, 16.6]
      - coverage: n3
        spacing: 0.7
        margin: 0.5
      - goto: [22.5, 16.6]
      - goto: [22.5, 15.0]
      - goto: [13.5, 15.0]
      - goto: [13.5, 16.6]
      - coverage: n2
        spacing: 0.7
        margin: 0.5
      - goto: [13.5, 16.6]
      - goto: [13.5, 15.0]
      - goto: [4.5, 15.0]
      - goto: [4.5, 16.6]
      - coverage: n1
        spacing: 0.7
        margin: 0.5
      - goto: [4.5, 16.6]
      - goto: [4.5, 15.0]
      - goto: [0.8, 15.0]
  # Through rooms of the three heights, with a kidnap from a low room to a high one.
  localize:
    fps: 3
    speed: 0.25
    turn_rate_deg: 30
    start: [1.5, 1.2, 0]
    nuisances: {noise_sigma: 1.5, exposure_drift: 0.04, motion_blur_s: 0.02}
    path:
      - goto: [4.5, 1.2]
      - goto: [4.5, -1.5]
      - goto: [7.5, -3.5]
      - goto: [4.5, -0.6]
      - goto: [4.5, 1.0]
      - goto: [22.5, 1.0]
      - goto: [22.5, -2.5]
      - goto: [25.5, -4.0]
      - kidnap: [31.5, 18.5, 90]
        carry: 5
      - goto: [31.5, 16.6]
      - goto: [31.5, 15.0]
      - goto: [18.0, 15.0]
      - goto: [18.0, 8.0]
