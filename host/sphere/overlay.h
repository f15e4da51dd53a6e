// `sphere detect --overlay DIR`: per image, a PNG of what was measured, for a user to check at a glance.
#pragma once
#include <string>

#include "common/image_io.h"
#include "sphere/detector.h"

namespace ballcal
{

// The overlay's file for an image: DIR/<image's file name without extension>.overlay.png.
std::string overlay_path(const std::string &dir, const std::string &image);
// Draws the frame (8-bit grey, 16-bit data scaled to its significant bits) in colour with, per sphere:
// the outline points used (green) and rejected (red), the fitted ellipse (cyan), the ellipse centre
// (yellow +), the corrected centre of the sphere's image (magenta x), and its index and flags (trusted:
// white "ok"; not trusted: orange). `r` needs the outlines (Detector::set_trace). Throws naming the file
// when it cannot be written.
void write_overlay(const std::string &dir, const std::string &image, const Image &img, const FrameReport &r);

} // namespace ballcal
