// Image input for the host tool: PGM (P5, 8/16 bit, bounded parser), PNG and TIFF
// (through OpenCV's decoders; colour converted to grey).
#pragma once
#include <cstdint>
#include <map>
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
// The same into `img`, whose buffer keeps its capacity.
void parse_pgm_into(const uint8_t *p, size_t n, const std::string &name, Image &img);
// Reads image files (PGM P5, PNG, TIFF: by content, not extension) into an Image, keeping its file
// buffer, and the Image's, from one frame to the next: a batch allocates nothing once warm.
class ImageReader
{
  public:
    void read(const std::string &path, Image &img);

  private:
    std::vector<uint8_t> file_;
    std::vector<uint8_t> raster_; // a PNG's decoded rows, kept from one frame to the next
    std::vector<uint8_t *> rows_;
};
// Loads PGM, PNG or TIFF (8/16 bit) from disk (by content, not extension). 16-bit data gets
// bits = significant_bits() (never more than a PGM's maxval allows).
Image load_image(const std::string &path);
// Where a calibration's images come from (docs/library.md, "Calibrations on data in memory"): files by
// default; the frames a caller holds in memory (the C API's and Python's calibrations from arrays), by the
// names its rig, wand session or frame set gives them, when any are added. Then every name must be one of
// them: nothing is read from disk in their place.
class ImageSource
{
  public:
    // Adds a frame under `name`; a second frame under one name is refused (exit 3, naming it).
    void add(const std::string &name, Image img);
    bool in_memory() const { return !held_.empty(); }
    // The frame held under `name`; a name not held is refused naming it (exit 3).
    const Image &get(const std::string &name) const;

  private:
    std::map<std::string, Image> held_;
};
// images->get(name), or (images nullptr or holding none) the file read into `loaded`.
const Image &read_image(const ImageSource *images, const std::string &name, Image &loaded);

// The bit depth the data holds: for 16-bit storage, the bit length of the
// largest pixel (at least 9), so that 10/12/14-bit data LSB-aligned in a
// 16-bit PNG, or in a PGM of maxval 65535, is measured as what it is; 8 for
// 8-bit storage.
uint8_t significant_bits(const Image &img);
// The same for 16-bit words in the caller's memory (rows `stride` bytes apart).
uint8_t significant_bits(const uint16_t *px, uint32_t width, uint32_t height, size_t stride);
// The images of a directory (.pgm, .png, .tif, .tiff, any case), sorted by name; throws naming the
// directory when it cannot be listed or holds none.
std::vector<std::string> list_images(const std::string &dir);
// Sets img.bits to `bits` (9..16 for 16-bit storage, 8 for 8-bit); throws
// naming `name` when a pixel does not fit in that many bits. `option` is the
// setting's name in messages, as the caller knows it (bits to the C API).
void set_bits(Image &img, int bits, const std::string &name, const std::string &option = "--bits");
// Writes a PGM (8 or 16 bit, maxval 2^bits - 1).
void save_pgm(const std::string &path, const Image &img);

} // namespace ballcal
