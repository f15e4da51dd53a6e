%YAML:1.0
---
image_width: 420
image_height: 540
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 1946.760162834838, 0., 827.41211017765704, 0.,
       1946.760162834838, -509.69274752588944, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ 0.028186436566906559, 0.019893467562585934, 0.00049801522915221173, 0.00085655354307590968, 0 ]
