# repeated-lamps: a 42 m corridor whose whole look repeats every 3.5 m.
# Identical lamp panels every 3.5 m, a ceiling texture laid from the corridor's
# corner with tiles of 1.75 m (the mirrored tiling repeats every 2 x 1.75 = 3.5 m),
# walls with the same period, an office door every 3.5 m on each side. Seen from
# anywhere but the ends, a view is the same as the view one period (3.5 m) further:
# the matcher finds a perfect match at the wrong place. The localize run is
# kidnapped by exactly one and two periods (it lands where it sees what it saw).
name: repeated-lamps
description: >-
  A 42 m corridor that repeats every 3.5 m (lamps, ceiling, walls, doors);
  kidnaps of exactly one and two periods.
ceiling_height: 2.6
camera:
  height: 0.15
  fov_deg: 100
spaces:
  - name: corridor
    kind: corridor
    rect: [0.0, 0.0, 42.0, 2.4]
    ceiling: {texture: gravel, tint: [0.97, 0.97, 1.0], tile: 1.75, anchor: corner}
    walls: {texture: brick, tint: [0.9, 0.88, 0.85], tile: 1.75, contrast: 0.7, anchor: corner}
    ceiling_objects:
      - {model: lamp_panel, at: [1.75, 1.2], angle_deg: 90}
      - {model: lamp_panel, at: [5.25, 1.2], angle_deg: 90}
      - {model: lamp_panel, at: [8.75, 1.2], angle_deg: 90}
      - {model: lamp_panel, at: [12.25, 1.2], angle_deg: 90}
      - {model: lamp_panel, at: [15.75, 1.2], angle_deg: 90}
      - {model: lamp_panel, at: [19.25, 1.2], angle_deg: 90}
      - {model: lamp_panel, at: [22.75, 1.2], angle_deg: 90}
      - {model: lamp_panel, at: [26.25, 1.2], angle_deg: 90}
      - {model: lamp_panel, at: [29.75, 1.2], angle_deg: 90}
      - {model: lamp_panel, at: [33.25, 1.2], angle_deg: 90}
      - {model: lamp_panel, at: [36.75, 1.2], angle_deg: 90}
      - {model: lamp_panel, at: [40.25, 1.2], angle_deg: 90}
      - {model: sprinkler, at: [0.60, 0.6]}
      - {model: sprinkler, at: [4.10, 0.6]}
      - {model: sprinkler, at: [7.60, 0.6]}
      - {model: sprinkler, at: [11.10, 0.6]}
      - {model: sprinkler, at: [14.60, 0.6]}
      - {model: sprinkler, at: [18.10, 0.6]}
      - {model: sprinkler, at: [21.60, 0.6]}
      - {model: sprinkler, at: [25.10, 0.6]}
      - {model: sprinkler, at: [28.60, 0.6]}
      - {model: sprinkler, at: [32.10, 0.6]}
      - {model: sprinkler, at: [35.60, 0.6]}
      - {model: sprinkler, at: [39.10, 0.6]}
    doors:
      - {at: [2.90, 2.4], width: 0.9}
      - {at: [6.40, 2.4], width: 0.9}
      - {at: [9.90, 2.4], width: 0.9}
      - {at: [13.40, 2.4], width: 0.9}
      - {at: [16.90, 2.4], width: 0.9}
      - {at: [20.40, 2.4], width: 0.9}
      - {at: [23.90, 2.4], width: 0.9}
      - {at: [27.40, 2.4], width: 0.9}
      - {at: [30.90, 2.4], width: 0.9}
      - {at: [34.40, 2.4], width: 0.9}
      - {at: [37.90, 2.4], width: 0.9}
      - {at: [41.40, 2.4], width: 0.9}
      - {at: [1.10, 0.0], width: 0.9}
      - {at: [4.60, 0.0], width: 0.9}
      - {at: [8.10, 0.0], width: 0.9}
      - {at: [11.60, 0.0], width: 0.9}
      - {at: [15.10, 0.0], width: 0.9}
      - {at: [18.60, 0.0], width: 0.9}
      - {at: [22.10, 0.0], width: 0.9}
      - {at: [25.60, 0.0], width: 0.9}
      - {at: [29.10, 0.0], width: 0.9}
      - {at: [32.60, 0.0], width: 0.9}
      - {at: [36.10, 0.0], width: 0.9}
      - {at: [39.60, 0.0], width: 0.9}
      - {at: [42.0, 1.2], width: 1.2, top: 2.1}
    windows:
      - {at: [0.0, 1.2], width: 1.4, bottom: 0.9, top: 2.2}
runs:
  # End to end and back, along two lanes.
  study:
    fps: 3
    speed: 0.25
    turn_rate_deg: 30
    start: [0.8, 0.9, 0]
    nuisances: {noise_sigma: 1.5, exposure_drift: 0.04, motion_blur_s: 0.02}
    path:
      - goto: [41.2, 0.9]
      - goto: [41.2, 1.5]
      - goto: [0.8, 1.5]
  # Westwards; put down exactly 3.5 m and then 7 m further on, facing the same way.
  localize:
    fps: 3
    speed: 0.25
    turn_rate_deg: 30
    start: [40.5, 1.3, 180]
    nuisances: {noise_sigma: 1.5, exposure_drift: 0.04, motion_blur_s: 0.02}
    path:
      - goto: [30.0, 1.3]
      - kidnap: [26.5, 1.3, 180]
        carry: 3
      - goto: [16.0, 1.3]
      - kidnap: [9.0, 1.3, 180]
        carry: 4
      - goto: [1.5, 1.2]
