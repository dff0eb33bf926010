# earthcut calibration: stereo (camera-to-camera, Zhang's method), LiDAR-to-camera, LiDAR-to-LiDAR and sensors-to-vehicle; see docs/calibration.md
kind: earthcut.calibration.stereo
version: 1
date: '2026-12-18T00:06:22+00:00'
source:
  kind: sim
  mission: missions/quick.yaml
  seed: 0
  views_planned: 15
  image_size: [1280, 720]
  ground: mission
  noise_scale: 1.0
  arm_q: [0.0, 3.32497, 3.43496, 2.90362]
  lidar_scans_per_view: 20
  sweeps: {boom: 7, swing: 9, stick: 9}
  stereo_views: {views: 15, boom: 7, swing: 9}
machine: {name: 'HX300-class 30 t excavator, 3.05 m arm', file: missions/machines/hx300.yaml}
board: {rows: 7, cols: 10, square_m: 0.1, border_m: 0.05}
residuals:
  stereo_rms_px: 0.0555
  left_rms_px: 0.0546
  right_rms_px: 0.0547
  views_used: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23, 24, 25, 26, 27,
    28, 29, 30, 31]
  per_view_rms_px:
  - [0.0616, 0.0901]
  - [0.084, 0.0701]
  - [0.0534, 0.0497]
  - [0.0725, 0.0753]
  - [0.0456, 0.0447]
  - [0.0679, 0.065]
  - [0.0607, 0.0634]
  - [0.0552, 0.0529]
  - [0.0684, 0.0575]
  - [0.0498, 0.0489]
  - [0.0491, 0.0452]
  - [0.0588, 0.0663]
  - [0.0522, 0.0461]
  - [0.0552, 0.0497]
  - [0.0569, 0.0594]
  - [0.0502, 0.0449]
  - [0.0475, 0.05]
  - [0.0522, 0.0496]
  - [0.0489, 0.0504]
  - [0.0456, 0.0454]
  - [0.0426, 0.043]
  - [0.0416, 0.0387]
  - [0.0492, 0.0479]
  - [0.0378, 0.0414]
  - [0.0401, 0.0421]
  - [0.0386, 0.0382]
  - [0.0426, 0.0497]
  - [0.0466, 0.0404]
  - [0.047, 0.0543]
  - [0.0759, 0.0773]
  - [0.0812, 0.075]
  views_skipped: []
  orientation_spread_deg: [24.24, 16.03]
stereo_camera:
  left:
    width: 1280
    height: 720
    fx: 907.3135
    fy: 905.3421
    cx: 646.2259
    cy: 355.6538
    distortion: [-0.110501, 0.0461831, 0.000633634, -0.000337708, -0.00972581]
  right:
    width: 1280
    height: 720
    fx: 895.6331
    fy: 896.3542
    cx: 634.6294
    cy: 363.1261
    distortion: [-0.0952701, 0.0299555, -0.000453476, 0.000336975, -0.0040057]
  right_from_left:
    R:
    - [0.999977322, 0.002612696, 0.006207236]
    - [-0.002639979, 0.999986874, 0.004391189]
    - [-0.006195682, -0.004407476, 0.999971093]
    T: [-0.3020179, 0.0022916, 0.0007156]
  right_in_left:
    xyz: [0.302022, -0.001499, 0.001149]
    rpy: [0.2516, -0.35565, 0.1497]
lidar_camera:
  cabin_lidar:
    camera_from_lidar:
      R:
      - [-0.00701344, -0.999954475, 0.006469935]
      - [-0.710487848, 0.000430029, -0.703709338]
      - [0.703674519, -0.009532233, -0.710458519]
      t: [1.471123, 3.071677, 0.460846]
    xyz: [1.47112, 3.07168, 0.46085]
    rpy: [-179.2313, -44.7226, -90.5656]
    residuals:
      rms_mm: 22.29
      views_used: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15]
      per_view_rms_mm: [20.92, 29.08, 16.66, 4.63, 23.98, 22.0, 4.24, 10.15, 28.68, 27.98, 13.39, 11.33, 23.81,
        14.57, 22.22]
      per_view_offset_mm: [1.13, -0.12, 1.2, -0.05, 0.1, 0.19, -0.13, 0.17, -0.77, -1.29, -0.33, -0.08, 0.23, -0.45,
        0.05]
      per_view_points: [4436, 3156, 2434, 1548, 4747, 3514, 1056, 3010, 5248, 5189, 2414, 1613, 8169, 2057, 4295]
      views_skipped: []
      normal_spread: 0.3771
      sigma_translation_mm: 0.757
      sigma_rotation_deg: 0.0097
  boom_lidar:
    camera_from_lidar:
      R:
      - [0.007532961, 0.004955716, -0.999959347]
      - [-0.999964918, -0.003625658, -0.007550972]
      - [-0.003662931, 0.999981148, 0.00492823]
      t: [-0.034195, -0.374365, 0.266452]
    xyz: [-0.03419, -0.37437, 0.26645]
    rpy: [89.7176, 0.2099, -89.5684]
    residuals:
      rms_mm: 25.21
      views_used: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15]
      per_view_rms_mm: [29.22, 25.21, 25.23, 27.3, 25.3, 23.64, 25.12, 25.87, 23.18, 22.81, 25.01, 25.33, 23.29,
        25.08, 22.7]
      per_view_offset_mm: [1.35, -0.28, 0.02, -0.04, -0.05, -0.11, 0.17, -0.21, 0.09, -0.16, -0.22, -0.59, -0.37,
        -0.02, 0.37]
      per_view_points: [10997, 2856, 2417, 4335, 6337, 8717, 3778, 12686, 6157, 6774, 7333, 7156, 8016, 2457, 3816]
      views_skipped: []
      normal_spread: 0.3771
      sigma_translation_mm: 0.533
      sigma_rotation_deg: 0.0163
lidar_lidar:
  boom_angle_offset_deg: 0.3395
  boom_lidar_radius_m: 4.4054
  cabin_lidar_in_b0:
    R:
    - [0.967066333, -0.004881462, 0.254477658]
    - [0.006765198, 0.99995581, -0.006527681]
    - [-0.254434548, 0.008034292, 0.967056623]
    t: [0.633162, -1.470913, 0.7592]
    xyz: [0.63316, -1.47091, 0.7592]
    rpy: [0.476, 14.7401, 0.4008]
  boom_lidar_in_boom:
    R:
    - [0.999965437, 0.003521933, 0.007531384]
    - [-0.007513014, -0.005200503, 0.999958254]
    - [0.003560953, -0.999980275, -0.005173862]
    t: [4.372994, 0.034201, 0.533389]
    xyz: [4.37299, 0.0342, 0.53339]
    rpy: [-90.2964, -0.204, -0.4305]
  residuals:
    rms_mm: 0.147
    rms_deg: 0.01657
    boom_angles_deg: [30.35, 20.35, 23.6833, 27.0167, 33.6833, 37.0167, 40.35]
    per_angle_mm: [0.053, 0.017, 0.035, 0.104, 0.187, 0.019, 0.319]
    per_angle_deg: [0.02581, 0.01358, 0.00867, 0.00883, 0.01976, 0.01019, 0.0206]
    references: {swing_axis_direction_deg: 0.035, swing_axis_from_boom_foot_mm: 3.8515, swing_axis_off_arm_plane_mm: 0.4958,
      stick_axis_direction_deg: 0.0051, stick_axis_along_boom_mm: -5.9146, stick_axis_across_boom_mm: -4.3981}
    sigma_offset_deg: 0.01826
    sigma_radius_mm: 0.892
    sigma_translation_mm: 0.843
    sigma_rotation_deg: 0.01432
  sweeps:
    swing_axis:
      angles_deg: [20.012, 15.009, 10.0056, 5.0024, -5.0024, -10.0047, -15.0073, -20.0094]
      rms_mm: 0.226
      rms_deg: 0.01371
      sigma_direction_deg: 0.01647
      sigma_place_mm: 2.077
    stick_axis:
      angles_deg: [3.5101, 7.0178, 10.5243, 14.036, 17.5382, 21.0472, 24.5502, 28.0588]
      rms_mm: 0.241
      rms_deg: 0.04218
      sigma_direction_deg: 0.00858
      sigma_place_mm: 2.43
    board_still_mm: [0.0, -0.42, -0.33, -0.17, -0.21, -0.4, -0.4]
    boom_lidar_board_offset_mm: [0.33, -0.26, -0.32, 0.14, 0.36, -0.12, 0.34]
sensors_to_vehicle:
  frame: 'b0: the boom link frame at zero boom angle (origin on the boom foot pin''s axis in the arm plane, axes
    the cabin''s); b0 <- sensor = rot_y(-(measured boom angle - offset)) @ mount on the boom, b0 <- cabin @ mount
    on the cabin'
  b0_in_cabin: [0.5, 0.0, 1.85]
  boom_angle_offset_deg: 0.3395
  capture_boom_angle_deg: 30.35
  sensors:
    cabin_lidar:
      link: cabin
      mount:
        R:
        - [0.967066333, -0.004881462, 0.254477658]
        - [0.006765198, 0.99995581, -0.006527681]
        - [-0.254434548, 0.008034292, 0.967056623]
        t: [1.133162, -1.470913, 2.6092]
        xyz: [1.13316, -1.47091, 2.6092]
        rpy: [0.476, 14.7401, 0.4008]
      in_b0_at_capture:
        R:
        - [0.967066333, -0.004881462, 0.254477658]
        - [0.006765198, 0.99995581, -0.006527681]
        - [-0.254434548, 0.008034292, 0.967056623]
        t: [0.633162, -1.470913, 0.7592]
        xyz: [0.63316, -1.47091, 0.7592]
        rpy: [0.476, 14.7401, 0.4008]
    boom_lidar:
      link: boom
      mount:
        R:
        - [0.999965437, 0.003521933, 0.007531384]
        - [-0.007513014, -0.005200503, 0.999958254]
        - [0.003560953, -0.999980275, -0.005173862]
        t: [4.372994, 0.034201, 0.533389]
        xyz: [4.37299, 0.0342, 0.53339]
        rpy: [-90.2964, -0.204, -0.4305]
      in_b0_at_capture:
        R:
        - [0.86412282, 0.50319854, 0.009109432]
        - [-0.007513014, -0.005200503, 0.999958254]
        - [0.503224907, -0.864155185, -0.000713335]
        t: [3.519944, 0.034201, 2.64907]
        xyz: [3.51994, 0.0342, 2.64907]
        rpy: [-90.0473, -30.2136, -0.4981]
    stereo_camera:
      link: boom
      mount:
        R:
        - [1.9076e-05, -0.999999994, -0.000103821]
        - [-0.99999997, -1.9051e-05, -0.00024486]
        - [0.000244858, 0.000103826, -0.999999965]
        t: [3.998656, 6.4e-05, 0.799888]
        xyz: [3.99866, 6.0e-05, 0.79989]
        rpy: [179.9941, -0.014, -89.9989]
      in_b0_at_capture:
        R:
        - [-0.000105949, -0.865985716, 0.500068724]
        - [-0.99999997, -1.9051e-05, -0.00024486]
        - [0.000221572, -0.500068735, -0.865985688]
        t: [3.062501, 6.4e-05, 2.692613]
        xyz: [3.0625, 6.0e-05, 2.69261]
        rpy: [-149.9955, -0.0127, -90.0061]
comparison: {translation_error_m: 0.000112479, rotation_error_deg: 0.00588064, focal_error_px: 0.133117, principal_point_error_px: 0.273251,
  cabin_lidar_camera_translation_error_m: 0.00174024, cabin_lidar_camera_rotation_error_deg: 0.0321595, boom_lidar_camera_translation_error_m: 0.000687006,
  boom_lidar_camera_rotation_error_deg: 0.0263766, boom_angle_offset_error_deg: 0.0104964, boom_lidar_radius_error_m: 0.000951938,
  cabin_lidar_mount_translation_error_m: 0.00181234, cabin_lidar_mount_rotation_error_deg: 0.0271645, cabin_lidar_b0_translation_error_m: 0.00181234,
  cabin_lidar_b0_rotation_error_deg: 0.0271645, boom_lidar_mount_translation_error_m: 0.00109747, boom_lidar_mount_rotation_error_deg: 0.0200497,
  boom_lidar_b0_translation_error_m: 0.00163576, boom_lidar_b0_rotation_error_deg: 0.024437, stereo_camera_mount_translation_error_m: 0.00134971,
  stereo_camera_mount_rotation_error_deg: 0.0152776, stereo_camera_b0_translation_error_m: 0.00161543, stereo_camera_b0_rotation_error_deg: 0.0147885,
  lidar_lidar_translation_error_m: 0.000734828, lidar_lidar_rotation_error_deg: 0.044606}
