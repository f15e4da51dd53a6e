#include "common/image_io.h"

#include "common/input.h"

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <cstring>
#include <fstream>
#include <stdexcept>

#include <opencv2/imgcodecs.hpp>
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
    throw std::runtime_error(name + ": " + what);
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

void pgm_truncated(const PgmHeader &h, size_t have, const std::string &name)
{
    if (have < h.need)
        bad(name, "PGM raster truncated: " + std::to_string(have) + " bytes, need " + std::to_string(h.need));
}

// The raster at src (h.need bytes) into img: 8-bit copied, 16-bit from big-endian, clamped to maxval.
void pgm_raster(const PgmHeader &h, const uint8_t *src, Image &img)
{
    img.width = h.width;
    img.height = h.height;
    img.bits = h.bits;
    img.data.resize(h.need);
    if (h.bpp == 1) {
        std::memcpy(img.data.data(), src, h.need);
        return;
    }
    auto *dst = reinterpret_cast<uint16_t *>(img.data.data()); // vector storage is aligned for it
    const uint16_t mv = uint16_t(h.maxval);
    for (size_t k = 0, m = size_t(h.width) * h.height; k < m; k++) {
        const uint16_t v = uint16_t((src[2 * k] << 8) | src[2 * k + 1]); // PGM is big-endian
        dst[k] = v > mv ? mv : v;
    }
}
} // namespace

void parse_pgm_into(const uint8_t *p, size_t n, const std::string &name, Image &img)
{
    const PgmHeader h = pgm_header(p, n, name);
    pgm_truncated(h, n - h.offset, name);
    pgm_raster(h, p + h.offset, img);
}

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
                return;
            }
            file_.resize(h.offset + h.need);
            f.read(file_.data() + head, h.offset + h.need - head);
            pgm_raster(h, file_.data() + h.offset, img);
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
    const cv::Mat raw(1, int(n), CV_8U, const_cast<uint8_t *>(data));
    cv::Mat m;
    try {
        m = cv::imdecode(raw, cv::IMREAD_ANYDEPTH | cv::IMREAD_ANYCOLOR);
    } catch (const cv::Exception &e) {
        bad(path, std::string(kind) + " could not be decoded (" + e.what() + ")");
    }
    if (m.empty()) bad(path, std::string(kind) + " could not be decoded");
    if (m.channels() == 3)
        cv::cvtColor(m, m, cv::COLOR_BGR2GRAY);
    else if (m.channels() == 4)
        cv::cvtColor(m, m, cv::COLOR_BGRA2GRAY);
    else if (m.channels() != 1)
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

std::vector<std::string> list_images(const std::string &dir)
{
    std::vector<std::string> out;
    std::error_code ec;
    for (const auto &de : std::filesystem::directory_iterator(dir, ec)) {
        std::string e = de.path().extension().string();
        for (auto &ch : e) ch = char(std::tolower(static_cast<unsigned char>(ch)));
        if (de.is_regular_file(ec) && (e == ".pgm" || e == ".png" || e == ".tif" || e == ".tiff"))
            out.push_back(de.path().string());
    }
    if (ec) bad(dir, "cannot list the directory (" + ec.message() + ")");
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
