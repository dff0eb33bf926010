# yaml-language-server: $schema=../../docs/schema/machine.schema.json
#
# A Hyundai HX300-class 30-ton crawler excavator (3.05 m arm).
#
# Sources (see ../shared/reference/machine-data.md in the project notes):
#  - HX300 service manual: boom 6.25 m, arm 3.05 m, operating weight 29.5 t, track
#    gauge 2.60 m, undercarriage 4.94 x 3.20 m, tail swing radius 3.20 m, 1.27 m^3 bucket.
#  - Pin geometry: a 30-t class arm (MathWorks Simscape excavator, design A), moved so that
#    the boom foot sits 0.50 m ahead of the swing axis and 1.85 m above track bottom.
#  - Cylinders, pumps, engine: estimates for the class (marked [E] in the notes).
#  - The H-link pin on the bucket is 20 % closer to the bucket pin than in the drawing
#    (and 15 deg further round it): the bucket rotates 169 deg, opening 33 deg past the stick.
# Retracted lengths were chosen so that reach, depth and dump height match the
# HX300 spec sheet (10.6 m / 7.2 m / 7.0 m); tests/test_model_workspace.py checks them.
name: HX300-class 30 t excavator, 3.05 m arm

undercarriage:
  length: 4.94
  width: 3.20
  height: 1.05
  track_gauge: 2.60
  track_width: 0.60
  drive_speed: 0.9          # m/s (3.3 km/h low range)
  turn_rate: 12             # deg/s spot turn
  mass: 9800

upper:
  bottom: 1.15              # counterweight clearance
  top: 3.10                 # cab roof
  front: 1.60
  tail_swing_radius: 3.20
  width: 2.99
  cab_width: 1.00
  mass: 13340

arm_offset: 0.0

# Arm-plane coordinates [r, z] (m) at the reference pose of the drawing.
pins:
  boom_foot:            [0.500, 1.850]
  boom_cylinder_base:   [1.400, 1.625]
  boom_cylinder_rod:    [2.182, 4.755]
  stick_cylinder_base:  [2.305, 5.277]
  stick_pin:            [6.201, 4.375]
  stick_cylinder_rod:   [6.164, 5.414]
  bucket_cylinder_base: [6.953, 4.792]
  side_link_pin:        [7.738, 2.748]
  bucket_pin:           [8.096, 2.084]
  bucket_cylinder_rod:  [8.523, 3.194]
  bucket_link_pin:      [8.606, 2.283]   # moved in from the reference drawing so the bucket opens 33 deg
  cutting_edge:         [8.850, 0.261]

cylinders:
  boom:   {count: 2, bore_mm: 145, rod_mm: 100, stroke: 1.40, retracted_length: 2.45, max_speed: 0.25, reference_speed: 0.15}
  stick:  {count: 1, bore_mm: 165, rod_mm: 115, stroke: 1.70, retracted_length: 3.32, max_speed: 0.35, reference_speed: 0.21}
  bucket: {count: 1, bore_mm: 145, rod_mm: 100, stroke: 1.15, retracted_length: 1.79, max_speed: 0.42, reference_speed: 0.25}

swing:
  displacement: 3.3e-3      # m^3 of oil per radian of cabin rotation (motor x reduction)
  max_rate: 55              # deg/s (about 9 rpm)
  reference_rate: 30        # deg/s
  max_acceleration: 30      # deg/s^2

hydraulics:
  pumps: 2
  pump_flow_lpm: 250        # each
  engine_power_kw: 196
  efficiency: 0.85
  relief_pressure_bar: 343
  tank_pressure_bar: 2
  valve_time_constant: 0.08

bucket:
  width: 1.45
  capacity: 1.27            # SAE heaped
  # inside of the shell at the reference pose, from the cutting edge round to the back: a flat
  # bottom plate 0.55 m long at 42 deg to the pin-edge line, then the wrapper as one arc (radius
  # 1.0 m) up to the back edge by the pin. [E] general-purpose bucket proportions: bottom plate
  # 40-45 deg to the tip-radius line and 0.25-0.3 of the 1.97 m tip radius long; the mouth (edge
  # to back edge) and the cross-section (0.82 m^2, 1.19 m^3 across the width) are those of the
  # earlier outline, whose first segment (61 deg) was the wrapper's start, not a floor. See docs/machine.md.
  outline:
    - [8.850, 0.262]
    - [9.034, 0.780]
    - [9.091, 1.089]
    - [9.049, 1.401]
    - [8.912, 1.683]
    - [8.694, 1.909]
    - [8.417, 2.057]
    - [8.107, 2.110]
  cutting_angle: [10, 70]   # deg between the tip's travel and the bottom plate: at least the heel's clearance,
                            # at most where the plate pushes soil ahead instead of cutting it [E]
  spill_angle: 30           # deg

link_masses:
  boom: 3500
  stick: 1700
  bucket: 1200

bodies:
  - {name: crawler, link: base, min: [-2.47, -1.60, 0.00], max: [2.47, 1.60, 1.05]}
  - {name: house, link: cabin, min: [-3.20, -1.50, 1.15], max: [1.20, 1.50, 2.45]}
  - {name: cab, link: cabin, min: [-0.30, 0.50, 1.15], max: [1.60, 1.50, 3.10]}
  - {name: boom_lower, link: boom, start: [0.35, 1.660], end: [2.95, 4.910], thickness: 1.20, width: 0.80, offset: 0.20}
  - {name: boom_upper, link: boom, start: [2.90, 4.850], end: [6.45, 4.340], thickness: 0.80, width: 0.80}
  - {name: boom_cylinders, link: boom, start: [1.40, 1.625], end: [2.182, 4.755], thickness: 0.35, width: 1.20}
  - {name: stick, link: stick, start: [6.11, 5.50], end: [8.20, 1.91], thickness: 0.70, width: 0.60, offset: 0.10}
  - {name: bucket, link: bucket, start: [8.096, 2.084], end: [8.850, 0.261], thickness: 1.00, width: 1.55, offset: 0.35}

sensors:
  cabin_lidar:
    link: cabin
    xyz: [1.10, -1.45, 2.60]
    rpy: [0, 15, 0]         # tilted 15 deg forward-down
    beams: 32
    columns: 1024
    rate: 10
    vertical_fov: [-22.5, 22.5]
    range_noise: 0.03
  boom_lidar:
    link: boom
    xyz: [4.40, 0.00, 0.55]  # just under the upper boom
    rpy: [-90, 0, 0]        # spin axis along the boom's pivot axis
    beams: 32
    columns: 1024
    rate: 10
    vertical_fov: [-22.5, 22.5]
    range_noise: 0.03
  stereo_camera:
    link: boom
    xyz: [4.00, 0.00, 0.80]  # left camera; the right one is 0.30 m across the boom
    rpy: [180, 0, -90]      # optical axis straight down from the boom, image top toward the stick
    baseline: 0.30
    width: 1280
    height: 720
    focal_px: 900
    rate: 2
  imus:
    cabin:  {link: cabin,  xyz: [0.00, 0.00, 2.50]}
    boom:   {link: boom,   xyz: [3.00, 0.00, 0.80]}
    stick:  {link: stick,  xyz: [1.00, 0.00, 0.20]}
    bucket: {link: bucket, xyz: [0.40, 0.00, 0.60]}
  # absolute encoder on the swing ring, zeroed at installation: the paper's "2 deg accuracy" is the
  # uncalibrated bound; what is left is a repeatable once-per-turn error, the 12-bit step and a little noise [E]
  swing_encoder: {resolution: 0.088, nonlinearity: 0.25, noise: 0.02}
  pressure_noise_bar: 2.0
