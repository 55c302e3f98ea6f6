cam0:
  T_cam_imu:
  - [0.0, -1.0, 0.0, 0.01]
  - [1.0, 0.0, 0.0, -0.02]
  - [0.0, 0.0, 1.0, 0.03]
  - [0.0, 0.0, 0.0, 1.0]
  cam_overlaps: [1]
  camera_model: pinhole
  distortion_coeffs: [-0.0105, 0.0474, -0.0442, 0.0079]
  distortion_model: equidistant
  intrinsics: [285.7, 286.1, 418.3, 401.9]
  resolution: [848, 800]
  rostopic: /camera/fisheye1/image_raw
cam1:
  T_cam_imu:
  - [0.0, -1.0, 0.0, -0.054]
  - [1.0, 0.0, 0.0, -0.02]
  - [0.0, 0.0, 1.0, 0.03]
  - [0.0, 0.0, 0.0, 1.0]
  T_cn_cnm1:
  - [1.0, 0.0, 0.0, -0.064]
  - [0.0, 1.0, 0.0, 0.0]
  - [0.0, 0.0, 1.0, 0.0]
  - [0.0, 0.0, 0.0, 1.0]
  camera_model: pinhole
  distortion_coeffs: [-0.0110, 0.0480, -0.0450, 0.0081]
  distortion_model: equidistant
  intrinsics: [284.9, 285.3, 425.2, 398.4]
  resolution: [848, 800]
