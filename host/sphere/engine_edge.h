// The double reference's edge locator (engine_edge.cpp), internal to sphere/engine.cpp: the core's
// bc_ray_edge in double, step for step, for the differential tests.
#pragma once

#include "sphere/engine_checks.h"

namespace ballcal::detail
{

// One ray's edge (bc_ray_edge): the crossing of its row or column, the plateaus along the ray, the rise, fall,
// levels and noise sample; false where the core returns an error.
bool ray_edge_d(const Image &img, const bc_ray &r, int pol, EdgeD &e);

} // namespace ballcal::detail
