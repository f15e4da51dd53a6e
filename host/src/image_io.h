// Image input for the host tool: PGM (P5, 8/16 bit, bounded parser) and PNG
// (through OpenCV; colour converted to grey).
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "ballcal/bc_core.h"

namespace ballcal
{

struct Image {
    uint32_t width = 0, height = 0;
    uint8_t bits = 8;          // significant bits (8, or 9..16 in 16-bit storage)
    std::vector<uint8_t> data; // row-major, no padding; 16-bit host order
    bc_frame frame() const;
    uint32_t at(uint32_t x, uint32_t y) const;
};

// Parses a binary PGM from memory. Throws std::runtime_error naming `name`
// and the problem. Bounded: never reads past `n`, rejects sizes above the
// core's bounds.
Image parse_pgm(const uint8_t *p, size_t n, const std::string &name);
// Loads PGM or PNG from disk (by content, not extension).
Image load_image(const std::string &path);
// Writes a PGM (8 or 16 bit, maxval 2^bits - 1).
void save_pgm(const std::string &path, const Image &img);

} // namespace ballcal
