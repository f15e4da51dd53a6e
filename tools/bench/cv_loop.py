"""make bench's OpenCV pipeline in Python, as a user writes it: cv2.imread each file, GaussianBlur 5x5,
Canny 50/150, findContours, fitEllipse, one thread (tools/bench/cv_loop.cpp is the C++ twin)."""
import sys

import cv2

cv2.setNumThreads(1)
found = 0
for path in sys.argv[1:]:
    m = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
    if m is None:
        sys.exit(f"cv_loop.py: {path}: OpenCV cannot read it")
    e = cv2.Canny(cv2.GaussianBlur(m, (5, 5), 0), 50, 150)
    cs, _ = cv2.findContours(e, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    found += sum(1 for c in cs if len(c) >= 20 and cv2.fitEllipse(c)[1][0] > 0)
print(f"{found} ellipses")
