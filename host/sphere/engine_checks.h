// The double reference's outline self-checks (engine_checks.cpp), internal to sphere/engine.cpp: the
// core's bc_shading, bc_levels and bc_self_check (common/src/bc_checks.c) in double, on one outline's
// edge points, for the differential tests.
#pragma once

#include <vector>

#include "sphere/engine.h"

namespace ballcal::detail
{

// One edge point of the double reference (bc_edge_pt in double: px, DN).
struct EdgeD {
    double x, y, grad, contrast, slope = 0, fall = 0, lv_in = 0, lv_out = 0, lout = 0, ramp = 0, dn = 0;
    int ray;
    bool sat;
    bool inlier = true;
};

// The core's shading: s.shade, shade_noise, shade_mean and SHADED, over the points use[] marks.
void shading_d(const std::vector<EdgeD> &pts, const std::vector<char> &use, SphereOut &sphere);
// The core's levels: s.level_shift, level_noise and SHADED; (cx, cy) the fitted ellipse's centre.
void levels_d(const std::vector<EdgeD> &pts, const std::vector<char> &use, double cx, double cy,
              SphereOut &sphere);
// The core's self_check: s.fit_pred and MODEL_MISMATCH.
void self_check_d(const std::vector<EdgeD> &pts, const std::vector<char> &use, SphereOut &sphere);

} // namespace ballcal::detail
