%YAML:1.0
---
image_width: 940
image_height: 710
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 5.0916714538245078e+03, 0., -5.0444252383205639e+02, 0.,
       5.0916714538245078e+03, 8.2675571654175042e+02, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ 5.3929123314675087e-02, 6.1641830078049492e-02,
       -5.5566184592241853e-04, -9.2312312515189458e-04, 0. ]
