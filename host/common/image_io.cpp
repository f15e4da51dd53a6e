#include "common/image_io.h"

#include "common/cv_codecs.h"
#include "common/input.h"
#include "common/printable.h"

#include <algorithm>
#include <cctype>
#include <csetjmp>
#include <filesystem>
#include <cstring>
#include <fstream>
#include <iostream>
#include <stdexcept>

#include <png.h>

#include <opencv2/imgproc.hpp>

namespace ballcal
{

bc_frame Image::frame() const
{
    bc_frame f;
    f.data = data.data();
    f.width = width;
    f.height = height;
    f.stride = width * (bits > 8 ? 2u : 1u);
    f.bits = bits;
    return f;
}

uint32_t Image::at(uint32_t x, uint32_t y) const
{
    if (bits == 8) return data[size_t(y) * width + x];
    uint16_t v;
    std::memcpy(&v, &data[(size_t(y) * width + x) * 2], 2);
    return v;
}

namespace
{
[[noreturn]] void bad(const std::string &name, const std::string &what)
{
    input_error(name, what);
}

// Reads one header token (skipping whitespace and comments) as a decimal
// number below `limit`.
uint64_t pgm_number(const uint8_t *p, size_t n, size_t &i, const std::string &name, const char *field,
                    uint64_t limit)
{
    for (;;) {
        while (i < n && (p[i] == ' ' || p[i] == '\t' || p[i] == '\r' || p[i] == '\n')) i++;
        if (i < n && p[i] == '#') {
            while (i < n && p[i] != '\n') i++;
            continue;
        }
        break;
    }
    if (i >= n) bad(name, std::string("PGM header ends before ") + field);
    if (p[i] < '0' || p[i] > '9') bad(name, std::string("PGM header: ") + field + " is not a number");
    uint64_t v = 0;
    while (i < n && p[i] >= '0' && p[i] <= '9') {
        v = v * 10 + uint64_t(p[i] - '0');
        if (v > limit) bad(name, std::string("PGM ") + field + " exceeds " + std::to_string(limit));
        i++;
    }
    return v;
}
} // namespace

Image parse_pgm(const uint8_t *p, size_t n, const std::string &name)
{
    Image img;
    parse_pgm_into(p, n, name, img);
    return img;
}

namespace
{
// A P5 header: the raster's size and depth, and where it starts.
struct PgmHeader {
    uint32_t width = 0, height = 0;
    uint64_t maxval = 0;
    uint8_t bits = 8;
    size_t offset = 0, bpp = 1, need = 0; // raster start, bytes a pixel, raster bytes
};

PgmHeader pgm_header(const uint8_t *p, size_t n, const std::string &name)
{
    if (n < 2 || p[0] != 'P') bad(name, "not a PGM file (no 'P' magic)");
    if (p[1] != '5') bad(name, std::string("unsupported PNM type P") + char(p[1]) + " (only binary P5 grey)");
    PgmHeader h;
    size_t i = 2;
    h.width = uint32_t(pgm_number(p, n, i, name, "width", BC_MAX_WIDTH));
    h.height = uint32_t(pgm_number(p, n, i, name, "height", BC_MAX_HEIGHT));
    h.maxval = pgm_number(p, n, i, name, "maxval", 65535);
    if (h.width < 8 || h.height < 8)
        bad(name,
            "image " + std::to_string(h.width) + "x" + std::to_string(h.height) + " is smaller than 8x8");
    if (h.maxval < 1) bad(name, "PGM maxval is 0");
    if (i >= n) bad(name, "PGM header has no pixel data");
    h.offset = i + 1; // exactly one whitespace byte before the raster
    h.bits = 1;
    while ((uint64_t(1) << h.bits) - 1 < h.maxval) h.bits++;
    if (h.bits < 8) h.bits = 8;
    h.bpp = h.maxval > 255 ? 2 : 1;
    if (h.bpp == 1 && h.bits > 8) h.bits = 8;
    h.need = size_t(h.width) * h.height * h.bpp;
    return h;
}

void pgm_truncated(const PgmHeader &header, size_t have, const std::string &name)
{
    if (have < header.need)
        bad(name,
            "PGM raster truncated: " + std::to_string(have) + " bytes, need " + std::to_string(header.need));
}

// A sample above the header's maxval: the file is not what its header says (16-bit data under an 8-bit
// maxval, a maxval that does not match the camera's depth), so its depth and thresholds would be wrong.
[[noreturn]] void pgm_above_maxval(const PgmHeader &header, size_t k, uint32_t v, const std::string &name)
{
    bad(name, "pixel (" + std::to_string(k % header.width) + ", " + std::to_string(k / header.width) +
                  ") is " + std::to_string(v) + ", above the PGM's maxval " + std::to_string(header.maxval) +
                  " (a sample must not exceed maxval: check the writer's maxval or bit depth)");
}

// An 8-bit raster against a maxval below 255.
void pgm_check8(const PgmHeader &header, const uint8_t *px, const std::string &name)
{
    if (header.maxval >= 255) return;
    for (size_t k = 0; k < header.need; k++)
        if (px[k] > header.maxval) pgm_above_maxval(header, k, px[k], name);
}

// The raster at src (h.need bytes) into img: 8-bit copied, 16-bit from big-endian; a sample above maxval
// is refused by name.
void pgm_raster(const PgmHeader &header, const uint8_t *src, Image &img, const std::string &name)
{
    if (header.bpp == 1) pgm_check8(header, src, name);
    img.width = header.width;
    img.height = header.height;
    img.bits = header.bits;
    img.data.resize(header.need);
    if (header.bpp == 1) {
        std::memcpy(img.data.data(), src, header.need);
        return;
    }
    auto *dst = reinterpret_cast<uint16_t *>(img.data.data()); // vector storage is aligned for it
    const uint16_t mv = uint16_t(header.maxval);
    for (size_t k = 0, m = size_t(header.width) * header.height; k < m; k++) {
        const uint16_t v = uint16_t((src[2 * k] << 8) | src[2 * k + 1]); // PGM is big-endian
        if (v > mv) pgm_above_maxval(header, k, v, name);
        dst[k] = v;
    }
}
} // namespace

void parse_pgm_into(const uint8_t *p, size_t n, const std::string &name, Image &img)
{
    const PgmHeader h = pgm_header(p, n, name);
    pgm_truncated(h, n - h.offset, name);
    pgm_raster(h, p + h.offset, img, name);
}

namespace
{
uint32_t be32(const uint8_t *p)
{
    return uint32_t(p[0]) << 24 | uint32_t(p[1]) << 16 | uint32_t(p[2]) << 8 | uint32_t(p[3]);
}

// The frame size a PNG or TIFF header declares, against the core's bounds, before anything is decoded
// (a small file can declare a huge raster: a 389 KB PNG of 20000 x 20000 decodes to 400 MB).
void check_declared_size(uint64_t w, uint64_t h, const char *kind, const std::string &path)
{
    if (w < 8 || h < 8 || w > BC_MAX_WIDTH || h > BC_MAX_HEIGHT)
        bad(path, std::string(kind) + " image size " + std::to_string(w) + "x" + std::to_string(h) +
                      " is outside 8x8.." + std::to_string(BC_MAX_WIDTH) + "x" +
                      std::to_string(BC_MAX_HEIGHT));
}

// PNG: the IHDR chunk comes first (8-byte signature, length 13, "IHDR", width, height: big-endian). The
// chunks before the image data are walked too: an animated PNG (an acTL chunk of more than one frame) is
// refused as a TIFF of several pages is, since a decoder gives its first frame alone.
void png_header(const uint8_t *p, size_t n, const std::string &path)
{
    if (n < 8 + 8 + 13 || be32(p + 8) != 13 || std::memcmp(p + 12, "IHDR", 4) != 0)
        bad(path, "PNG has no IHDR header chunk (a truncated or corrupt file)");
    check_declared_size(be32(p + 16), be32(p + 20), "PNG", path);
    for (size_t at = 8; at + 12 <= n;) {
        const uint64_t len = be32(p + at);
        if (std::memcmp(p + at + 4, "IDAT", 4) == 0) break;
        if (std::memcmp(p + at + 4, "acTL", 4) == 0 && len >= 8 && at + 12 + 8 <= n && be32(p + at + 8) > 1)
            bad(path, "PNG is animated (" + std::to_string(be32(p + at + 8)) +
                          " frames); ballcal measures one frame per file (give each frame as its own file)");
        at += 12 + len;
    }
}

// TIFF: walks the chain of image file directories (each a page), bounded by the file's bytes; refuses a
// file of more than one page (one frame per file: a page after the first would go unmeasured) and a first
// page whose declared size is out of bounds.
void tiff_header(const uint8_t *p, size_t n, const std::string &path)
{
    const bool le = p[0] == 'I';
    auto u16 = [&](size_t o) { return le ? uint32_t(p[o] | p[o + 1] << 8) : uint32_t(p[o] << 8 | p[o + 1]); };
    auto u32 = [&](size_t o) {
        return le ? uint32_t(p[o]) | uint32_t(p[o + 1]) << 8 | uint32_t(p[o + 2]) << 16 |
                        uint32_t(p[o + 3]) << 24
                  : be32(p + o);
    };
    if (n < 8) bad(path, "TIFF header truncated");
    uint64_t ifd = u32(4);
    uint64_t width = 0, height = 0;
    bool have_w = false, have_h = false;
    size_t pages = 0;
    constexpr size_t kMaxPages = 1000;
    while (ifd != 0 && pages <= kMaxPages) {
        if (ifd + 2 > n)
            bad(path, "TIFF: page " + std::to_string(pages + 1) + "'s directory at byte " +
                          std::to_string(ifd) + " is beyond the file's " + std::to_string(n) +
                          " bytes (a truncated or corrupt file)");
        const uint64_t entries = u16(size_t(ifd));
        if (ifd + 2 + 12 * entries + 4 > n)
            bad(path, "TIFF: page " + std::to_string(pages + 1) + "'s directory of " +
                          std::to_string(entries) +
                          " entries runs past the file's end (a truncated or corrupt file)");
        if (pages == 0)
            for (uint64_t e = 0; e < entries; e++) {
                const size_t o = size_t(ifd + 2 + 12 * e);
                const uint32_t tag = u16(o), type = u16(o + 2), count = u32(o + 4);
                if ((tag != 256 && tag != 257) || count != 1) continue;
                const uint64_t v = type == 3 ? u16(o + 8) : type == 4 ? u32(o + 8) : 0;
                if (type != 3 && type != 4)
                    bad(path, std::string("TIFF: ") + (tag == 256 ? "ImageWidth" : "ImageLength") +
                                  " is not an integer field");
                (tag == 256 ? width : height) = v;
                (tag == 256 ? have_w : have_h) = true;
            }
        pages++;
        ifd = u32(size_t(ifd + 2 + 12 * entries));
    }
    if (pages > 1)
        bad(path, "TIFF holds " +
                      (pages > kMaxPages ? "more than " + std::to_string(kMaxPages) : std::to_string(pages)) +
                      " pages; ballcal measures one frame per file (split it into one file per page, e.g. "
                      "tiffsplit)");
    if (!have_w || !have_h) bad(path, "TIFF has no ImageWidth or ImageLength (a corrupt file)");
    check_declared_size(width, height, "TIFF", path);
}
} // namespace

namespace
{
// ---- PNG through libpng, with its messages kept from the terminal --------------------------------------
// (OpenCV's PNG decoder leaves libpng's default handlers in place, which print "libpng error: ..." and
// "libpng warning: ..." on stderr.) The decode below is plain C data between setjmp and the longjmp of an
// error: no C++ object is created or destroyed in that window.
struct PngSource {
    const uint8_t *p;
    size_t n, at;
    bool truncated;
};

void png_read_mem(png_structp s, png_bytep out, size_t len)
{
    auto *src = static_cast<PngSource *>(png_get_io_ptr(s));
    if (len > src->n - src->at) {
        src->truncated = true;
        png_error(s, "truncated");
    }
    std::memcpy(out, src->p + src->at, len);
    src->at += len;
}
void png_quiet_error(png_structp s, png_const_charp)
{
    png_longjmp(s, 1);
}
void png_quiet_warning(png_structp, png_const_charp) {}

// The decoded raster: rows of `channels` samples (1 grey, 3 RGB; alpha stripped) of 8 or 16 bits, host
// order, in buffers the reader keeps. png_decode_c returns false on a decoding error (the source's
// `truncated` says which kind).
struct PngOut {
    std::vector<uint8_t> &data;
    std::vector<png_bytep> &rows;
    uint32_t width = 0, height = 0;
    int channels = 0, depth = 0;
};

bool png_decode_c(PngSource &src, PngOut &o)
{
    png_structp s =
        png_create_read_struct(PNG_LIBPNG_VER_STRING, nullptr, png_quiet_error, png_quiet_warning);
    if (!s) return false;
    png_infop info = png_create_info_struct(s);
    if (!info || setjmp(png_jmpbuf(s))) {
        png_destroy_read_struct(&s, info ? &info : nullptr, nullptr);
        return false;
    }
    png_set_read_fn(s, &src, png_read_mem);
    png_set_user_limits(s, BC_MAX_WIDTH, BC_MAX_HEIGHT);
    png_read_info(s, info);
    png_uint_32 w = 0, h = 0;
    int depth = 0, ctype = 0;
    png_get_IHDR(s, info, &w, &h, &depth, &ctype, nullptr, nullptr, nullptr);
    if (ctype == PNG_COLOR_TYPE_PALETTE) {
        png_set_palette_to_rgb(s);
        // a palette's tRNS expands to an alpha channel: stripped, as OpenCV's grey read ignores it
        if (png_get_valid(s, info, PNG_INFO_tRNS)) png_set_strip_alpha(s);
    }
    if (ctype == PNG_COLOR_TYPE_GRAY && depth < 8) png_set_expand_gray_1_2_4_to_8(s);
    if (ctype & PNG_COLOR_MASK_ALPHA) png_set_strip_alpha(s);
    if (depth == 16) png_set_swap(s); // host order (x86, ARM: little-endian)
    png_set_interlace_handling(s);
    png_read_update_info(s, info);
    o.width = w;
    o.height = h;
    o.channels = png_get_channels(s, info);
    o.depth = png_get_bit_depth(s, info);
    const size_t rowbytes = png_get_rowbytes(s, info);
    if (o.data.size() < rowbytes * h) png_error(s, "buffer"); // sized by png_decode from IHDR
    for (png_uint_32 y = 0; y < h; y++) o.rows[y] = o.data.data() + size_t(y) * rowbytes;
    png_read_image(s, o.rows.data());
    png_read_end(s, nullptr);
    png_destroy_read_struct(&s, &info, nullptr);
    return true;
}

// Sizes the buffers from the header (checked: png_header), then decodes. After the transforms a pixel is
// 1 sample (grey, grey + alpha) or 3 (RGB, RGBA, palette) of 1 or 2 bytes.
void png_decode(const uint8_t *p, size_t n, PngOut &o, const std::string &path)
{
    const uint64_t w = be32(p + 16), h = be32(p + 20), depth = p[24], ctype = p[25];
    o.data.resize(size_t(w * h * (ctype & 2 ? 3 : 1) * (depth == 16 ? 2 : 1)));
    o.rows.resize(size_t(h));
    PngSource src{p, n, 0, false}; // outside the setjmp frame: read after a longjmp
    if (!png_decode_c(src, o))
        bad(path, src.truncated ? "PNG could not be decoded: the file ends inside its image data (truncated)"
                                : "PNG could not be decoded: its image data or a chunk is corrupt");
    if (o.depth != 8 && o.depth != 16) bad(path, "PNG has an unsupported bit depth");
}

} // namespace

void ImageReader::read(const std::string &path, Image &img)
{
    // Bounded: the largest frame the core takes, 16 bits a pixel, plus room for a header (a PNG or TIFF
    // of noise can exceed its raw size a little). A FIFO or /dev/zero is refused rather than read without
    // end.
    InputFile f(path, size_t(BC_MAX_WIDTH) * BC_MAX_HEIGHT * 2 + (size_t(1) << 20));
    const size_t size = f.size(), head = std::min(size, size_t(4096));
    file_.resize(head);
    f.read(file_.data(), head);
    if (head >= 2 && file_[0] == 'P' && head < size) {
        // An 8-bit PGM's raster is read straight into the image (one copy, not two); a header longer
        // than the first 4 KiB (comments) takes the whole-file path below.
        PgmHeader h;
        bool parsed = true;
        try {
            h = pgm_header(file_.data(), head, path);
        } catch (const std::runtime_error &) {
            parsed = false;
        }
        if (parsed) {
            pgm_truncated(h, size - h.offset, path);
            if (h.bpp == 1) {
                img.width = h.width;
                img.height = h.height;
                img.bits = 8;
                img.data.resize(h.need);
                const size_t have = std::min(head - h.offset, h.need);
                std::memcpy(img.data.data(), file_.data() + h.offset, have);
                f.read(img.data.data() + have, h.need - have);
                pgm_check8(h, img.data.data(), path);
                return;
            }
            file_.resize(h.offset + h.need);
            f.read(file_.data() + head, h.offset + h.need - head);
            pgm_raster(h, file_.data() + h.offset, img, path);
            img.bits = std::min(img.bits, significant_bits(img));
            return;
        }
    }
    file_.resize(size);
    f.read(file_.data() + head, size - head);
    const uint8_t *data = file_.data();
    const size_t n = size;
    if (n >= 2 && data[0] == 'P') {
        parse_pgm_into(data, n, path, img);
        if (img.bits > 8) img.bits = std::min(img.bits, significant_bits(img));
        return;
    }
    static const uint8_t png_sig[8] = {0x89, 'P', 'N', 'G', 0x0D, 0x0A, 0x1A, 0x0A};
    const bool png = n >= 8 && std::memcmp(data, png_sig, 8) == 0;
    const bool tiff = n >= 4 && ((data[0] == 'I' && data[1] == 'I' && data[2] == 42 && data[3] == 0) ||
                                 (data[0] == 'M' && data[1] == 'M' && data[2] == 0 && data[3] == 42));
    if (!png && !tiff) bad(path, "unknown image format (expected PGM P5, PNG or TIFF)");
    const char *kind = png ? "PNG" : "TIFF";
    if (png)
        png_header(data, n, path);
    else
        tiff_header(data, n, path);
    cv::Mat m;
    // OpenCV's own text (assertions, "nelems == m.total()") is not for the user: the file and the kind
    // of problem are named instead
    const std::string corrupt =
        std::string(kind) + " could not be decoded (a corrupt, truncated or unsupported " + kind + " file)";
    try {
        if (png) {
            PngOut po{raster_, rows_};
            png_decode(data, n, po, path);
            m = cv::Mat(int(po.height), int(po.width),
                        CV_MAKETYPE(po.depth == 16 ? CV_16U : CV_8U, po.channels), po.data.data());
            if (m.channels() == 3) cv::cvtColor(m, m, cv::COLOR_RGB2GRAY);
        } else {
            const cv::Mat raw(1, int(n), CV_8U, const_cast<uint8_t *>(data));
            try {
                m = cvcodecs::imdecode(raw, cv::IMREAD_ANYDEPTH | cv::IMREAD_ANYCOLOR); // quiet: cv_codecs.h
            } catch (const std::runtime_error &e) { // the codecs not loaded
                bad(path, std::string("cannot decode a ") + kind + ": " + e.what());
            }
            if (m.empty()) bad(path, corrupt);
            if (m.channels() == 3)
                cv::cvtColor(m, m, cv::COLOR_BGR2GRAY);
            else if (m.channels() == 4)
                cv::cvtColor(m, m, cv::COLOR_BGRA2GRAY);
        }
    } catch (const cv::Exception &) {
        bad(path, corrupt);
    }
    if (m.channels() != 1)
        bad(path,
            std::string(kind) + " has " + std::to_string(m.channels()) + " channels (1, 3 or 4 expected)");
    if (m.depth() != CV_8U && m.depth() != CV_16U)
        bad(path, std::string(kind) +
                      " depth is not 8 or 16 bit unsigned (float and signed data are not measured)");
    if (m.cols < 8 || m.rows < 8 || uint32_t(m.cols) > BC_MAX_WIDTH || uint32_t(m.rows) > BC_MAX_HEIGHT)
        bad(path, "image size " + std::to_string(m.cols) + "x" + std::to_string(m.rows) +
                      " is outside 8x8.." + std::to_string(BC_MAX_WIDTH) + "x" +
                      std::to_string(BC_MAX_HEIGHT));
    img.width = uint32_t(m.cols);
    img.height = uint32_t(m.rows);
    img.bits = m.depth() == CV_8U ? 8 : 16;
    const size_t bpp = img.bits > 8 ? 2 : 1;
    img.data.resize(size_t(img.width) * img.height * bpp);
    for (int y = 0; y < m.rows; y++)
        std::memcpy(&img.data[size_t(y) * img.width * bpp], m.ptr(y), img.width * bpp);
    if (img.bits > 8) img.bits = significant_bits(img);
}

Image load_image(const std::string &path)
{
    ImageReader r;
    Image img;
    r.read(path, img);
    return img;
}

void ImageSource::add(const std::string &name, Image img)
{
    if (name.empty()) bad("an image in memory", "has no name (the name its input file lists it by)");
    if (!held_.emplace(name, std::move(img)).second)
        bad(name, "is given twice among the images in memory (each name is one image)");
}

const Image &ImageSource::get(const std::string &name) const
{
    const auto it = held_.find(name);
    if (it == held_.end())
        bad(name, "is not among the " + std::to_string(held_.size()) +
                      " images given in memory (with images in memory, every image the input names is one "
                      "of them)");
    return it->second;
}

const Image &read_image(const ImageSource *images, const std::string &name, Image &loaded)
{
    return images && images->in_memory() ? images->get(name) : (loaded = load_image(name));
}

std::vector<std::string> list_images(const std::string &dir)
{
    namespace fs = std::filesystem;
    std::vector<std::string> out;
    // entries named as images that are not image files: never skipped in silence
    std::vector<std::pair<std::string, std::string>> odd;
    std::error_code ec;
    fs::directory_iterator it(dir, ec), end;
    if (ec) bad(dir, "cannot list the directory (" + ec.message() + ")");
    for (; it != end; it.increment(ec)) {
        if (ec) bad(dir, "cannot list the directory (" + ec.message() + ")");
        const fs::directory_entry &de = *it;
        std::string e = de.path().extension().string();
        for (auto &ch : e) ch = char(std::tolower(static_cast<unsigned char>(ch)));
        if (e != ".pgm" && e != ".png" && e != ".tif" && e != ".tiff") continue;
        std::error_code sec;
        const fs::file_status st = fs::status(de.path(), sec); // follows a symbolic link
        if (st.type() == fs::file_type::regular) {
            out.push_back(de.path().string());
            continue;
        }
        std::error_code lec;
        const bool link = fs::is_symlink(fs::symlink_status(de.path(), lec));
        const fs::file_type t = st.type();
        const std::string kind = t == fs::file_type::directory ? "a directory"
                                 : t == fs::file_type::fifo    ? "a FIFO (named pipe)"
                                 : t == fs::file_type::socket  ? "a socket"
                                 : t == fs::file_type::block || t == fs::file_type::character
                                     ? "a device"
                                     : "not a file that can be read";
        std::string why = kind;
        if (link && t == fs::file_type::not_found)
            why = "a dangling symbolic link (its target does not exist)";
        else if (link && sec)
            why = "a symbolic link that cannot be followed (" + sec.message() + ")";
        else if (link)
            why = "a symbolic link to " + kind;
        odd.emplace_back(de.path().string(), why);
    }
    if (!odd.empty()) {
        std::sort(odd.begin(), odd.end());
        std::string list;
        for (const auto &o : odd) list += (list.empty() ? "" : "; ") + printable(o.first) + " is " + o.second;
        bad(dir, "holds " + std::to_string(odd.size()) + (odd.size() == 1 ? " entry" : " entries") +
                     " named as an image that " + (odd.size() == 1 ? "is" : "are") + " not an image file: " +
                     list + " (remove or rename " + (odd.size() == 1 ? "it" : "them") + ")");
    }
    if (out.empty()) bad(dir, "the directory holds no image (.pgm, .png, .tif, .tiff)");
    std::sort(out.begin(), out.end());
    return out;
}

uint8_t significant_bits(const Image &img)
{
    if (img.bits <= 8) return 8;
    return significant_bits(reinterpret_cast<const uint16_t *>(img.data.data()), img.width, img.height,
                            size_t(img.width) * 2);
}

uint8_t significant_bits(const uint16_t *px, uint32_t width, uint32_t height, size_t stride)
{
    uint16_t mx = 0;
    for (uint32_t y = 0; y < height; y++) {
        const uint16_t *row =
            reinterpret_cast<const uint16_t *>(reinterpret_cast<const uint8_t *>(px) + y * stride);
        for (uint32_t x = 0; x < width; x++) mx = row[x] > mx ? row[x] : mx;
    }
    uint8_t b = 9;
    while (b < 16 && (uint32_t(mx) >> b) != 0) b++;
    return b;
}

void set_bits(Image &img, int bits, const std::string &name, const std::string &option)
{
    if (img.bits <= 8) {
        if (bits != 8)
            bad(name, "is 8-bit data; " + option + " " + std::to_string(bits) + " needs a 16-bit image");
        return;
    }
    if (bits < 9 || bits > 16)
        bad(name, "is 16-bit storage; " + option + " must be 9..16, not " + std::to_string(bits));
    const size_t n = size_t(img.width) * img.height;
    for (size_t k = 0; k < n; k++) {
        uint16_t v;
        std::memcpy(&v, &img.data[2 * k], 2);
        if ((uint32_t(v) >> bits) != 0)
            bad(name, "pixel (" + std::to_string(k % img.width) + ", " + std::to_string(k / img.width) +
                          ") is " + std::to_string(v) + ", above " + option + " " + std::to_string(bits) +
                          " (max " + std::to_string((1u << bits) - 1u) + ")");
    }
    img.bits = uint8_t(bits);
}

void save_pgm(const std::string &path, const Image &img)
{
    std::ofstream out(path, std::ios::binary);
    if (!out) throw std::runtime_error(path + ": cannot create file");
    const uint32_t maxval = (1u << img.bits) - 1;
    out << "P5\n" << img.width << " " << img.height << "\n" << maxval << "\n";
    if (img.bits == 8) {
        out.write(reinterpret_cast<const char *>(img.data.data()), std::streamsize(img.data.size()));
    } else {
        std::vector<uint8_t> be(img.data.size());
        for (size_t k = 0; k + 1 < img.data.size(); k += 2) {
            uint16_t v;
            std::memcpy(&v, &img.data[k], 2);
            be[k] = uint8_t(v >> 8);
            be[k + 1] = uint8_t(v & 0xFF);
        }
        out.write(reinterpret_cast<const char *>(be.data()), std::streamsize(be.size()));
    }
    if (!out) throw std::runtime_error(path + ": write failed");
}

} // namespace ballcal
