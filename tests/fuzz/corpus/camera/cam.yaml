%YAML:1.0
---
image_width: 1392
image_height: 1040
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 2000., 0., 695.5, 0., 2000., 519.5, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -0.05, 0., 0., 0., 0. ]
