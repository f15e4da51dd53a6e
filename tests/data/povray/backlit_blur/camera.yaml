%YAML:1.0
---
image_width: 400
image_height: 420
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 2.5252949479809868e+03, 0., -1.3022364790454480e+02, 0.,
       2.5252949479809868e+03, -3.0674636209479695e+02, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ 0., 0., 0., 0., 0. ]
