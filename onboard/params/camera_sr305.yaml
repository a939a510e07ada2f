%YAML 1.2
---
# Default camera of the vehicle: Intel RealSense SR305 colour stream, 1280 x 720 px,
# about 68 x 41.5 deg field of view; nominal intrinsics (fx = fy = 640 / tan 34 deg,
# principal point at the image centre, no distortion), not a calibration of a unit:
# calibrate the real camera with `ftground calibrate`.
# Mounted 5 cm below the centre of mass, looking down, image top toward the nose.
# Camera intrinsics (px) and mounting; frames and units: CONVENTIONS.md.
# camera frame: OpenCV (x right, y down, z along the optical axis);
# R_b_c rotates camera vectors into the body frame (FRD); t_b_c_m: camera position in FRD, m.
# distortion_coefficients: OpenCV order k1 k2 p1 p2 [k3 ...].
# Written by onboard.vision.camera_files.save_opencv; read by any cv::FileStorage.
# Regenerate with: python -m onboard.vision.camera_files
image_width: 1280
image_height: 720
camera_name: realsense_sr305_color
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 948.83901984815361, 0., 639.5, 0., 948.83901984815361, 359.5,
       0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ 0., 0., 0., 0., 0. ]
R_b_c: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 0., -1., 0., 1., 0., 0., 0., 0., 1. ]
t_b_c_m: !!opencv-matrix
   rows: 3
   cols: 1
   dt: d
   data: [ 0., 0., 0.050000000000000003 ]
