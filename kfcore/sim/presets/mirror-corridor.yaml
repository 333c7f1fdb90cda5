# mirror-corridor: a site that looks the same turned around.
# Two rooms at the two ends of a 10 m corridor; the whole building is symmetric
# under a 180 degree turn about its centre (10, 2): every space's textures are
# laid from its own centre (anchor: centre, a tile corner there: the mirrored
# tiling is symmetric about it), the walls from their start corners, and every
# lamp, detector, window, door and cupboard has its twin at the turned place.
# A frame taken at (x, y, heading) is the frame taken at
# (20 - x, 4 - y, heading + 180): a match can come out rotated by 180 degrees
# and 2 * |(x, y) - (10, 2)| metres away.
name: mirror-corridor
description: >-
  Two rooms on a 10 m corridor, the whole site symmetric under a 180 deg turn
  about its centre (a view and the turned-around view are the same image).
ceiling_height: 2.6
camera:
  height: 0.15
  fov_deg: 100
spaces:
  - name: west
    kind: room
    rect: [0.0, 0.0, 5.0, 4.0]
    ceiling: {texture: brick, tint: [1.0, 0.97, 0.93], tile: 2.0, anchor: centre}
    walls: {texture: coffee, tint: [0.9, 0.86, 0.8], tile: 1.6, anchor: corner}
    ceiling_objects:
      - {model: square_lamp, at: [1.3, 1.0]}
      - {model: square_lamp, at: [3.7, 3.0]}
      - {model: ac_outlet, at: [1.4, 3.0], angle_deg: 20}
      - {model: smoke_detector, at: [3.9, 1.2]}
      - {model: sprinkler, at: [2.5, 0.6]}
    windows:
      - {at: [0.0, 2.6], width: 1.4, bottom: 0.9, top: 2.2}
    furniture:
      - {kind: cupboard, box: [0.05, 3.45, 1.5, 3.95], height: 1.9, surface: {texture: camera, tint: 0.85, anchor: corner}}
  - name: corridor
    kind: corridor
    rect: [5.0, 1.0, 15.0, 3.0]
    ceiling: {texture: gravel, tint: [0.95, 0.95, 1.0], tile: 1.5, anchor: centre}
    walls: {texture: page, tint: [0.9, 0.9, 0.85], tile: 1.2, anchor: corner}
    ceiling_objects:
      - {model: lamp_panel, at: [6.5, 2.0], angle_deg: 90}
      - {model: lamp_panel, at: [9.0, 2.0], angle_deg: 90}
      - {model: lamp_panel, at: [11.0, 2.0], angle_deg: 90}
      - {model: lamp_panel, at: [13.5, 2.0], angle_deg: 90}
      - {model: smoke_detector, at: [8.0, 1.5]}
      - {model: smoke_detector, at: [12.0, 2.5]}
    doors:
      - {at: [7.5, 1.0], width: 0.9}
      - {at: [12.5, 3.0], width: 0.9}
  - name: east
    kind: room
    rect: [15.0, 0.0, 20.0, 4.0]
    ceiling: {texture: brick, tint: [1.0, 0.97, 0.93], tile: 2.0, anchor: centre}
    walls: {texture: coffee, tint: [0.9, 0.86, 0.8], tile: 1.6, anchor: corner}
    ceiling_objects:
      - {model: square_lamp, at: [18.7, 3.0]}
      - {model: square_lamp, at: [16.3, 1.0]}
      - {model: ac_outlet, at: [18.6, 1.0], angle_deg: 200}
      - {model: smoke_detector, at: [16.1, 2.8]}
      - {model: sprinkler, at: [17.5, 3.4]}
    windows:
      - {at: [20.0, 1.4], width: 1.4, bottom: 0.9, top: 2.2}
    furniture:
      - {kind: cupboard, box: [18.5, 0.05, 19.95, 0.55], height: 1.9, surface: {texture: camera, tint: 0.85, anchor: corner}}
doorways:
  - {between: [west, corridor], at: [5.0, 2.0], width: 0.9, height: 2.05}
  - {between: [corridor, east], at: [15.0, 2.0], width: 0.9, height: 2.05}
runs:
  # West room swept, the corridor driven eastwards, the east room swept, and back.
  study:
    fps: 3
    speed: 0.25
    turn_rate_deg: 30
    start: [4.4, 2.0, 180]
    nuisances: {noise_sigma: 1.5, exposure_drift: 0.04, motion_blur_s: 0.02}
    path:
      - coverage: west
        spacing: 0.5
        margin: 0.5
      - goto: [4.4, 2.0]
      - goto: [15.6, 2.0]
      - coverage: east
        spacing: 0.5
        margin: 0.5
        along: y
      - goto: [15.6, 2.0]
      - goto: [5.6, 2.0]
  # The turned-around run: from the east room westwards, along other lines.
  localize:
    fps: 3
    speed: 0.25
    turn_rate_deg: 30
    start: [18.5, 2.5, 180]
    nuisances: {noise_sigma: 1.5, exposure_drift: 0.04, motion_blur_s: 0.02}
    path:
      - goto: [16.0, 2.4]
      - goto: [15.4, 2.0]
      - goto: [11.0, 1.6]
      - goto: [8.0, 2.4]
      - goto: [4.6, 2.0]
      - goto: [2.0, 1.5]
      - goto: [1.2, 3.0]
      - turn: 90
