# faint-ceiling: ceilings whose texture is at the level of the sensor noise.
# Painted ceilings and walls: every ceiling texture is turned down (contrast) so
# that its standard deviation in a frame is about 1.5 times the sensor noise of
# the runs (noise_sigma 2 gray levels): 3 gray levels. Lamps are few; between
# them the frames hold little but noise, and motion blur smooths the rest away.
name: faint-ceiling
description: >-
  Two rooms and a corridor with painted ceilings: texture std about 1.5x the
  sensor noise (2 gray levels), few lamps.
ceiling_height: 2.6
camera:
  height: 0.15
  fov_deg: 100
spaces:
  - name: west
    kind: room
    rect: [0.0, 0.0, 6.0, 5.0]
    ceiling: {texture: gravel, tint: [1.0, 0.98, 0.95], tile: 2.0, contrast: 0.12}
    walls: {texture: moon, tint: [0.85, 0.84, 0.82], tile: 1.5, contrast: 0.3}
    ceiling_objects:
      - {model: square_lamp, at: [3.0, 2.5]}
      - {model: smoke_detector, at: [1.2, 4.0]}
    windows:
      - {at: [0.0, 2.5], width: 1.6, bottom: 0.9, top: 2.2}
  - name: corridor
    kind: corridor
    rect: [6.0, 1.5, 14.0, 3.5]
    ceiling: {texture: grass, tint: [0.98, 0.98, 1.0], tile: 1.5, contrast: 0.16}
    walls: {texture: moon, tint: [0.82, 0.82, 0.8], tile: 1.5, contrast: 0.3}
    ceiling_objects:
      - {model: lamp_panel, at: [8.0, 2.5], angle_deg: 90}
      - {model: lamp_panel, at: [12.0, 2.5], angle_deg: 90}
    doors:
      - {at: [10.0, 1.5], width: 0.9}
  - name: east
    kind: room
    rect: [14.0, 0.0, 19.0, 5.0]
    ceiling: {texture: moon, tint: [1.0, 1.0, 0.97], tile: 1.8, contrast: 0.24}
    walls: {texture: moon, tint: [0.86, 0.85, 0.84], tile: 1.5, contrast: 0.3}
    ceiling_objects:
      - {model: square_lamp, at: [16.5, 2.5]}
      - {model: sprinkler, at: [18.0, 1.0]}
    windows:
      - {at: [16.5, 5.0], width: 1.6, bottom: 0.9, top: 2.2}
doorways:
  - {between: [west, corridor], at: [6.0, 2.5], width: 0.9, height: 2.05}
  - {between: [corridor, east], at: [14.0, 2.5], width: 0.9, height: 2.05}
runs:
  study:
    fps: 3
    speed: 0.25
    turn_rate_deg: 30
    start: [5.4, 2.5, 180]
    nuisances: {noise_sigma: 2.0, exposure_drift: 0.04, motion_blur_s: 0.02}
    path:
      - coverage: west
        spacing: 0.5
        margin: 0.5
      - goto: [5.4, 2.5]
      - goto: [14.6, 2.5]
      - coverage: east
        spacing: 0.5
        margin: 0.5
        along: y
      - goto: [14.6, 2.5]
      - goto: [6.6, 2.5]
  localize:
    fps: 3
    speed: 0.25
    turn_rate_deg: 30
    start: [13.4, 2.2, 180]
    nuisances: {noise_sigma: 2.0, exposure_drift: 0.04, motion_blur_s: 0.02}
    path:
      - goto: [7.0, 2.8]
      - goto: [4.5, 1.0]
      - goto: [1.0, 3.8]
      - kidnap: [17.5, 3.8, 0]
        carry: 4
      - goto: [15.0, 1.0]
