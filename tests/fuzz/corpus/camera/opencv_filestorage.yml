%YAML:1.0
---
calibration_time: "Mon 21 Dec 2026 00:30:00 UTC"
# flags: +fix_principal_point
nr_of_frames: 25
image_width: 1392
image_height: 1040
camera_name: cam0
lens: "Fujinon HF16XA-5M, f 16 mm"
square_size: 50.
flags: 14
sensor:
   vendor: Sony
   model: IMX304
   pixel_um: 3.4500000000000002e+00
used_views: [ 0, 1, 2, 5 ]
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 1.2345000000000000e+03, 0., 6.3925000000000000e+02, 0.,
       1.2307500000000000e+03, 5.1150000000000000e+02, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -2.0999999999999999e-01, 5.0000000000000003e-02,
       1.0000000000000000e-04, -2.0000000000000001e-04,
       1.0000000000000000e-02 ]
avg_reprojection_error: 3.1199999999999999e-02
