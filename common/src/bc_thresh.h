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

/* After the first passes (objects of the frame's polarity and of the other), when the frame has two classes
 * (bc_set_thresholds left ws->dim 2): the dim thresholds (ws->tile_thr3) from the tiles' backgrounds outside
 * the objects found, and ws->dim 1 when a plateau only they find exists. Returns ws->dim. Overwrites
 * ws->tile_hist. */
int bc_dim_thresholds(const bc_frame *f, bc_workspace *ws, const uint32_t roi[4]);

/* The threshold (frame DN, foreground as the other polarity's) of holes in object o: objects of the other
 * polarity inside it, measured against its own level. Returns 1, or 0 when it has too few samples or no
 * value can be such a hole. Overwrites ws->hist. */
int bc_hole_threshold(const bc_frame *f, bc_workspace *ws, const bc_blob_info *o, uint32_t *thr);

#endif
