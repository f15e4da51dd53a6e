/*
 * The outline's self-checks (bc_checks.c), internal to common/src: what
 * bc_measure_sphere (bc_sphere.c) asks of a fitted outline before it trusts
 * its centre. Each reads the points ws->pts[0 .. n) (inlier = used) and the
 * ray directions ws->dir_c/s, and sets its fields and flags of s.
 */
#ifndef BALLCAL_BC_CHECKS_H
#define BALLCAL_BC_CHECKS_H

#include <stddef.h>

#include "ballcal/bc_core.h"

/* The first harmonic of the interior rise over the contrast (s->shade,
 * shade_noise, shade_mean); SHADED beyond 3 sigma and 0.007. Overwrites
 * ws->scratch. */
void bc_shading(bc_workspace *ws, size_t n, bc_sphere *s);

/* The outlines at 80 % and 20 % of the contrast against each other
 * (s->level_shift, level_noise; s->ellipse must be fitted); SHADED beyond
 * 4 sigma and 0.012 px. Overwrites ws->resid. */
void bc_levels(bc_workspace *ws, size_t n, bc_sphere *s);

/* The outline RMS the pixel noise predicts (s->fit_pred_px); MODEL_MISMATCH
 * beyond 3 of it + 0.03 px. Overwrites ws->scratch. */
void bc_self_check(bc_workspace *ws, size_t n, bc_sphere *s);

#endif
