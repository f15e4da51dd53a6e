<?xml version="1.0"?>
<opencv_storage>
<calibration_time>"Mon 21 Dec 2026 00:30:00 UTC"</calibration_time>
<!-- flags: +fix_principal_point -->
<nr_of_frames>25</nr_of_frames>
<image_width>1392</image_width>
<image_height>1040</image_height>
<camera_name>cam0</camera_name>
<lens>"Fujinon HF16XA-5M, f 16 mm"</lens>
<square_size>50.</square_size>
<flags>14</flags>
<sensor>
  <vendor>Sony</vendor>
  <model>IMX304</model>
  <pixel_um>3.4500000000000002e+00</pixel_um></sensor>
<used_views>
  0 1 2 5</used_views>
<camera_matrix type_id="opencv-matrix">
  <rows>3</rows>
  <cols>3</cols>
  <dt>d</dt>
  <data>
    1.2345000000000000e+03 0. 6.3925000000000000e+02 0.
    1.2307500000000000e+03 5.1150000000000000e+02 0. 0. 1.</data></camera_matrix>
<distortion_coefficients type_id="opencv-matrix">
  <rows>1</rows>
  <cols>5</cols>
  <dt>d</dt>
  <data>
    -2.0999999999999999e-01 5.0000000000000003e-02
    1.0000000000000000e-04 -2.0000000000000001e-04
    1.0000000000000000e-02</data></distortion_coefficients>
<avg_reprojection_error>3.1199999999999999e-02</avg_reprojection_error>
</opencv_storage>
