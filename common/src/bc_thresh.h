/*
 * The core's thresholds stage (bc_thresh.c), internal to common/src: what
 * bc_find_blobs (bc_blobs.c) asks of it before it labels.
 */
#ifndef BALLCAL_BC_THRESH_H
#define BALLCAL_BC_THRESH_H

#include <stdint.h>

#include "ballcal/bc_core.h"

/* The region searched: the ROI clipped to the frame, or the whole frame. */
void bc_roi_of(const bc_frame *f, const bc_params *p, uint32_t r[4]);

/* The frame's noise (ws->noise_q8), polarity (ws->polarity), global
 * threshold (ws->threshold; xm, tt: scan_row's form of it), per-tile
 * thresholds (ws->local, ws->tile_thr) and the other polarity's (ws->other,
 * ws->tile_thr2), from sparse samples of the ROI. Returns 1 when there is
 * something to label, 0 when nothing can be foreground (ws->flat for a frame
 * with no contrast), or a negative bc_err. */
int bc_set_thresholds(const bc_frame *f, const bc_params *p, bc_workspace *ws, const uint32_t roi[4], uint32_t *xm,
                      uint32_t *tt);

#endif
