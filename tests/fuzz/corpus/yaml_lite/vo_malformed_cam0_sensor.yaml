%YAML:1.0
sensor_type: camera
comment: quadnav test fixture cam0 (a rectified pinhole pair, 0.11 m baseline)
T_BS:
  cols: 4
  rows: 4
  data: [1.0, 0.0, 0.0, 0.0,
         0.0, 1.0, 0.0, 0.0,
         0.0, 0.0, 1.0, 0.0,
         0.0, 0.0, 0.0, 1.0]
rate_hz: 20
resolution: [64, 48]
camera_model: pinhole
intrinsics: [40.0, 40.0, 31.5, 23.5]
