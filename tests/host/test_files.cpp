// Images, folders, terminal output and camera files as a user campaign met them (issue 36, part B): each
// case through the command line (exit code and message) or the reader it goes through.
#include <array>
#include <cmath>
#include <csetjmp>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <nlohmann/json.hpp>
#include <png.h>

#include "host_test_util.h"
#include "common/camera.h"
#include "common/image_io.h"
#include "common/input.h"
#include "common/printable.h"
#include "sphere/detector.h"

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace
{

namespace fs = std::filesystem;

void expect_absent(const Run &r, const std::string &needle)
{
    if (r.out.find(needle) != std::string::npos) {
        print_error("output:\n%s\n(must not contain '%s')\n", r.out.c_str(), needle.c_str());
        fail();
    }
}

// A shell word for a path (the names below hold escape bytes, spaces and newlines).
std::string q(const std::string &s)
{
    std::string o = "'";
    for (char c : s) o += c == '\'' ? std::string("'\\''") : std::string(1, c);
    return o + "'";
}

const std::string D = "build/test/files";
const std::string P = "tests/data/povray/spheres_a";

void write(const std::string &path, const std::string &bytes)
{
    std::ofstream(path, std::ios::binary) << bytes;
}

// A small frame of three spheres (200 x 160, 8-bit), rendered once.
std::string frame()
{
    const std::string f = D + "/s8.pgm";
    if (!fs::exists(f)) {
        fs::create_directories(D);
        const Run r = run("sphere render -o " + f + " --random 3 --width 200 --height 160 --fx 400 --seed 1");
        assert_int_equal(r.code, 0);
    }
    return f;
}

// ---- 1: a threshold beyond the frame's depth, samples above the PGM's maxval ----------------------------

void test_threshold_and_maxval(void **)
{
    const std::string f = frame();
    write(D + "/thr300.json", R"({"format":"ballcal-params","version":1,"detect":{"threshold":300}})");
    write(D + "/thr255.json", R"({"format":"ballcal-params","version":1,"detect":{"threshold":255}})");
    write(D + "/thr120.json", R"({"format":"ballcal-params","version":1,"detect":{"threshold":120}})");
    // was: exit 0, "spheres": [], "rejected": []
    expect(run("sphere detect " + f + " --params " + D + "/thr300.json --json"), 3,
           f + ": detect.threshold 300 (" + D +
               "/thr300.json) is not below the full scale of the frame's 8-bit "
               "pixels (255): no pixel can be above it. A threshold is 1..254 DN");
    expect(run("sphere detect " + f + " --params " + D + "/thr255.json"), 3, "detect.threshold 255");
    const Run ok = run("sphere detect " + f + " --params " + D + "/thr120.json --json");
    expect(ok, 0, "\"threshold\":120");
    assert_int_equal(nlohmann::json::parse(ok.out)["spheres"].size(), 3);
    // 12-bit data in a 16-bit PGM: the limit is the frame's depth
    ballcal::Image img = ballcal::load_image(f), deep = img;
    deep.bits = 12;
    deep.data.assign(size_t(img.width) * img.height * 2, 0);
    for (uint32_t y = 0; y < img.height; y++)
        for (uint32_t x = 0; x < img.width; x++) {
            const uint16_t v = uint16_t(img.at(x, y) * 16u);
            std::memcpy(&deep.data[(size_t(y) * img.width + x) * 2], &v, 2);
        }
    ballcal::save_pgm(D + "/d12.pgm", deep);
    write(D + "/thr5000.json", R"({"format":"ballcal-params","version":1,"detect":{"threshold":5000}})");
    expect(run("sphere detect " + D + "/d12.pgm --params " + D + "/thr5000.json"), 3,
           "is not below the full scale of the frame's 12-bit pixels (4095)");

    // PGM samples above maxval (was: 8-bit measured as if maxval were 255; 16-bit clamped to maxval, the
    // frame then flat, "threshold": 65535). Small files (read whole) and large ones (read in place).
    auto pgm8 = [](uint32_t w, uint32_t h, int maxval, uint32_t x, uint32_t y, uint8_t v) {
        std::string px(size_t(w) * h, char(maxval / 2));
        px[size_t(y) * w + x] = char(v);
        return "P5\n" + std::to_string(w) + " " + std::to_string(h) + "\n" + std::to_string(maxval) + "\n" +
               px;
    };
    write(D + "/mv_small.pgm", pgm8(16, 16, 100, 3, 2, 200));
    write(D + "/mv_large.pgm", pgm8(80, 64, 100, 70, 60, 101));
    expect(run("sphere detect " + D + "/mv_small.pgm"), 3,
           D + "/mv_small.pgm: pixel (3, 2) is 200, above the PGM's maxval 100");
    expect(run("sphere detect " + D + "/mv_large.pgm --json"), 3,
           D + "/mv_large.pgm: pixel (70, 60) is 101, above the PGM's maxval 100");
    auto pgm16 = [](uint32_t w, uint32_t h, int maxval, uint32_t x, uint32_t y, uint16_t v) {
        std::string px(size_t(w) * h * 2, '\0');
        const size_t k = (size_t(y) * w + x) * 2;
        px[k] = char(v >> 8);
        px[k + 1] = char(v & 255);
        return "P5\n" + std::to_string(w) + " " + std::to_string(h) + "\n" + std::to_string(maxval) + "\n" +
               px;
    };
    write(D + "/mv16_small.pgm", pgm16(16, 16, 4095, 15, 15, 7168));
    write(D + "/mv16_large.pgm", pgm16(80, 64, 1023, 1, 40, 1024));
    expect(run("sphere detect " + D + "/mv16_small.pgm"), 3,
           "pixel (15, 15) is 7168, above the PGM's maxval 4095");
    expect(run("sphere detect " + D + "/mv16_large.pgm"), 3,
           "pixel (1, 40) is 1024, above the PGM's maxval 1023");
    // at maxval is fine
    write(D + "/mv_at.pgm", pgm8(16, 16, 100, 3, 2, 100));
    expect(run("sphere detect " + D + "/mv_at.pgm --json"), 0, "\"bits\":8");
}

// ---- 2: a TIFF of two pages; entries of a folder that are not image files --------------------------------

void test_tiff_pages_and_folder_entries(void **)
{
    const std::string f = frame();
    const cv::Mat m = cv::imread(f, cv::IMREAD_GRAYSCALE);
    assert_true(cv::imwritemulti(D + "/two.tif", std::vector<cv::Mat>{m, m}));
    assert_true(cv::imwrite(D + "/one.tif", m));
    // was: page 1 measured, page 2 ignored in silence
    expect(run("sphere detect " + D + "/two.tif"), 3,
           D + "/two.tif: TIFF holds 2 pages; ballcal measures one frame per file");
    expect(run("sphere detect " + D + "/one.tif"), 0, "3 spheres");

    const std::string dir = D + "/odd";
    fs::remove_all(dir);
    fs::create_directories(dir + "/d.pgm");
    fs::copy_file(f, dir + "/a.pgm");
    fs::create_symlink("gone.pgm", dir + "/b.pgm");
    assert_int_equal(mkfifo((dir + "/c.png").c_str(), 0600), 0);
    fs::create_symlink("d.pgm", dir + "/e.tif");
    fs::create_symlink("f.tiff", dir + "/f.tiff"); // a loop
    write(dir + "/notes.txt", "not an image, not named as one\n");
    // was: a.pgm measured, exit 0, the rest skipped without a word
    for (const char *mode : {"", " --json"}) {
        const Run r = run("sphere detect " + dir + mode);
        expect(r, 3,
               dir + ": holds 5 entries named as an image that are not an image file: " + dir +
                   "/b.pgm is a dangling symbolic link (its target does not exist); " + dir +
                   "/c.png is a FIFO (named pipe); " + dir + "/d.pgm is a directory; " + dir +
                   "/e.tif is a symbolic link to a directory; " + dir +
                   "/f.tiff is a symbolic link that cannot be followed");
        expect_absent(r, "spheres"); // refused before anything is measured
    }
    fs::remove_all(dir);
}

// ---- 3: overlays into the folder the frames come from ---------------------------------------------------

void test_overlay_dir_refused(void **)
{
    const std::string dir = D + "/in";
    fs::remove_all(dir);
    fs::create_directories(dir);
    fs::copy_file(frame(), dir + "/a.pgm");
    expect(run("sphere detect " + dir + " --overlay " + dir), 2,
           "--overlay " + dir + ": is the input folder " + dir +
               ": the overlays (*.overlay.png) would be measured as frames by the next run over it");
    expect(run("sphere detect " + dir + " --overlay " + dir + "/./"), 2, "is the input folder " + dir);
    // through a folder that does not exist yet (mkdir -p would make it, and its .. is the input folder)
    expect(run("sphere detect " + dir + " --overlay " + dir + "/nosuch/.."), 2, "is the input folder " + dir);
    expect(run("sphere detect " + dir + " --overlay " + dir + "/zz/../."), 2, "is the input folder " + dir);
    expect(run("sphere detect " + dir + "/a.pgm --overlay " + D + "/in/../in"), 2,
           "is the folder of the input " + dir + "/a.pgm");
    expect(run("sphere detect " + dir + " --overlay " + dir + "/check.png"), 2,
           "is inside the input folder " + dir + " under " + dir + "/check.png, a folder named as an image");
    // nothing was written by the refusals; a plain sub-folder is not read by the next run and is allowed
    assert_false(fs::exists(dir + "/a.overlay.png") || fs::exists(dir + "/check.png"));
    expect(run("sphere detect " + dir + " --overlay " + dir + "/overlays -q"), 0, "3 spheres");
    assert_true(fs::exists(dir + "/overlays/a.overlay.png"));
    const Run again = run("sphere detect " + dir + " --json");
    expect(again, 0, "a.pgm");
    assert_int_equal(std::count(again.out.begin(), again.out.end(), '\n'), 1);
    fs::remove_all(dir);
}

// ---- 4: file names on the terminal ----------------------------------------------------------------------

void test_names_escaped(void **)
{
    using ballcal::printable;
    // the one escaping function: control bytes C-style, bytes that are not UTF-8 as \xHH, C1 controls,
    // line separators and bidi overrides escaped; printable UTF-8 kept; idempotent without '\' escaping
    const std::string raw = "a\x1b[31m\n\t\\caf\xc3\xa9\xc2\x9b\xe2\x80\xae\xff\x07";
    assert_string_equal(printable(raw).c_str(), "a\\x1b[31m\\n\\t\\\\caf\xc3\xa9\\xc2\\x9b\\u202e\\xff\\x07");
    assert_string_equal(printable(printable(raw), false).c_str(), printable(raw).c_str());
    assert_string_equal(printable("\xe6\x97\xa5\xe6\x9c\xac.pgm").c_str(), "\xe6\x97\xa5\xe6\x9c\xac.pgm");
    assert_string_equal(printable("\xc0\xaf\xed\xa0\x80").c_str(),
                        "\\xc0\\xaf\\xed\\xa0\\x80"); // overlong, surrogate
    assert_true(ballcal::valid_utf8("caf\xc3\xa9") && !ballcal::valid_utf8("caf\xe9"));
    expect_error([] { ballcal::input_error("x\x1b]0;T\x07.pgm", "bad"); }, "x\\x1b]0;T\\x07.pgm: bad");

    const std::string dir = D + "/names";
    fs::remove_all(dir);
    fs::create_directories(dir);
    const std::string f = frame();
    const std::string evil = dir + "/red\x1b[31mX\x1b]0;TITLE\x07.pgm", nl = dir + "/two\nlines.pgm",
                      latin1 = dir + "/caf\xe9.pgm", utf8 = dir + "/caf\xc3\xa9.pgm";
    for (const auto &n : {evil, nl, latin1, utf8}) fs::copy_file(f, n);
    // text: the table on stdout (was: ESC[31m, ESC]0;TITLE BEL reached the terminal; a newline split the
    // line)
    Run r = run("sphere detect " + q(dir));
    expect(r, 0, dir + "/red\\x1b[31mX\\x1b]0;TITLE\\x07.pgm: 200x160, 3 spheres");
    expect(r, 0, dir + "/two\\nlines.pgm: 200x160, 3 spheres");
    expect(r, 0, dir + "/caf\\xe9.pgm: 200x160");
    expect(r, 0, dir + "/caf\xc3\xa9.pgm: 200x160"); // printable UTF-8 as it is
    expect_absent(r, "\x1b");
    expect_absent(r, "\x07");
    // JSON: escaped by the writer, one record a line; a name that is not UTF-8 given as \xHH (was: the JSON
    // writer's exception, "[json.exception.type_error.316] invalid UTF-8 byte")
    r = run("sphere detect " + q(dir) + " --json");
    expect(r, 0, "red\\u001b[31mX\\u001b]0;TITLE\\u0007.pgm");
    expect_absent(r, "\x1b");
    expect_absent(r, "json.exception");
    std::istringstream lines(r.out);
    std::vector<std::string> names;
    for (std::string l; std::getline(lines, l);) names.push_back(nlohmann::json::parse(l)["image"]);
    assert_int_equal(names.size(), 4);
    assert_string_equal(names[0].c_str(), utf8.c_str());
    assert_string_equal(names[1].c_str(), (dir + "/caf\\xe9.pgm").c_str());
    assert_string_equal(names[2].c_str(), evil.c_str());
    assert_string_equal(names[3].c_str(), nl.c_str());
    // messages on stderr: a reader's (input_error), the CLI's last print, CLI11's, an unknown command
    r = run("sphere detect " + q(dir + "/no\x1b[2Jne.pgm"));
    expect(r, 3, dir + "/no\\x1b[2Jne.pgm: cannot open (no such file)");
    expect_absent(r, "\x1b");
    write(D + "/bad\x1b[5m.pgm", "P5\n16 16\n255\n");
    r = run("sphere detect " + q(D + "/bad\x1b[5m.pgm") + " " + f);
    expect(r, 3, D + "/bad\\x1b[5m.pgm: PGM raster truncated");
    expect(r, 3, "3 spheres"); // the good one still measured
    expect_absent(r, "\x1b");
    r = run("sphere detect " + f + " " + q("--\x1b[31m"));
    expect(r, 2, "--\\x1b[31m");
    expect_absent(r, "\x1b");
    r = run("sphere " + q("det\x1b[31m"));
    expect(r, 2, "no command 'det\\x1b[31m'");
    expect_absent(r, "\x1b");
    r = run("sphere detect " + q(dir) + " --overlay " + q(dir + "/\x1b[31m.png"));
    expect(r, 2, "--overlay " + dir + "/\\x1b[31m.png: is inside");
    expect_absent(r, "\x1b");
    fs::remove_all(dir);
}

// ---- 5: PNG and TIFF headers checked before decoding; no library text --------------------------------

uint32_t crc32(const std::string &b)
{
    uint32_t c = 0xFFFFFFFFu;
    for (unsigned char ch : b) {
        c ^= ch;
        for (int k = 0; k < 8; k++) c = (c >> 1) ^ (0xEDB88320u & (0u - (c & 1u)));
    }
    return c ^ 0xFFFFFFFFu;
}

std::string be32(uint32_t v)
{
    return {char(v >> 24), char(v >> 16), char(v >> 8), char(v)};
}

std::string png_chunk(const std::string &type, const std::string &data)
{
    return be32(uint32_t(data.size())) + type + data + be32(crc32(type + data));
}

// A TIFF (little-endian) of `pages` pages of w x h 8-bit grey, each one strip of `w * h` bytes that the
// file does not hold when `data` is false.
std::string tiff(uint32_t w, uint32_t h, int pages, bool data)
{
    auto le16 = [](uint32_t v) { return std::string{char(v), char(v >> 8)}; };
    auto le32 = [](uint32_t v) { return std::string{char(v), char(v >> 8), char(v >> 16), char(v >> 24)}; };
    const uint32_t n = 9, ifd = 2 + 12 * n + 4, start = 8 + ifd * uint32_t(pages);
    std::string t = "II*";
    t += '\0';
    t += le32(8);
    for (int p = 0; p < pages; p++) {
        t += le16(n);
        const std::array<std::array<uint32_t, 3>, 9> e = {{{256, 4, w},
                                                           {257, 4, h},
                                                           {258, 3, 8},
                                                           {259, 3, 1},
                                                           {262, 3, 1},
                                                           {273, 4, start + uint32_t(p) * w * h},
                                                           {277, 3, 1},
                                                           {278, 4, h},
                                                           {279, 4, w * h}}};
        for (const auto &x : e)
            t += le16(x[0]) + le16(x[1]) + le32(1) + (x[1] == 3 ? le16(x[2]) + le16(0) : le32(x[2]));
        t += le32(p + 1 < pages ? 8 + ifd * uint32_t(p + 1) : 0);
    }
    if (data)
        for (int p = 0; p < pages; p++)
            for (uint32_t k = 0; k < w * h; k++) t += char(k * 7);
    return t;
}

void expect_no_library_text(const Run &r)
{
    for (const char *s :
         {"OpenCV", "libpng", "imdecode", "WARN", "Assertion", "CV_IO_MAX", "nelems", "TIFFRead"})
        expect_absent(r, s);
}

void test_image_headers_and_library_text(void **)
{
    fs::create_directories(D);
    const std::string sig = "\x89PNG\r\n\x1a\n";
    auto ihdr = [](uint32_t w, uint32_t h) { return be32(w) + be32(h) + std::string{8, 0, 0, 0, 0}; };
    // a PNG declaring 20000 x 20000: refused from its header (was: decoded, 400 MB, then refused)
    write(D + "/big.png", sig + png_chunk("IHDR", ihdr(20000, 20000)) + png_chunk("IEND", ""));
    Run r = run("sphere detect " + D + "/big.png");
    expect(r, 3, D + "/big.png: PNG image size 20000x20000 is outside 8x8..8192x8192");
    expect_no_library_text(r);
    // an animated PNG: one frame per file, as for TIFF pages (a decoder gives the first frame alone)
    write(D + "/anim.png", sig + png_chunk("IHDR", ihdr(16, 16)) + png_chunk("acTL", be32(2) + be32(0)) +
                               png_chunk("IEND", ""));
    expect(run("sphere detect " + D + "/anim.png"), 3,
           D + "/anim.png: PNG is animated (2 frames); ballcal measures one frame per file");
    // a TIFF declaring 60000 x 60000 (was: OpenCV's CV_IO_MAX_IMAGE_PIXELS assertion text)
    write(D + "/huge.tif", tiff(60000, 60000, 1, false));
    r = run("sphere detect " + D + "/huge.tif");
    expect(r, 3, D + "/huge.tif: TIFF image size 60000x60000 is outside 8x8..8192x8192");
    expect_no_library_text(r);
    write(D + "/tiny.tif", tiff(4, 4, 1, true));
    expect(run("sphere detect " + D + "/tiny.tif"), 3, "TIFF image size 4x4 is outside");
    write(D + "/three.tif", tiff(16, 16, 3, true));
    expect(run("sphere detect " + D + "/three.tif"), 3, "TIFF holds 3 pages");
    std::string loop = tiff(16, 16, 1, true);
    loop.replace(8 + 2 + 12 * 9, 4, std::string{8, 0, 0, 0}); // the next page is the first again
    write(D + "/loop.tif", loop);
    expect(run("sphere detect " + D + "/loop.tif"), 3, "TIFF holds more than 1000 pages");
    // corrupt and truncated data: named, and nothing of libpng's, libtiff's or OpenCV's own text
    std::vector<uchar> good;
    cv::imencode(".png", cv::imread(frame(), cv::IMREAD_GRAYSCALE), good);
    write(D + "/trunc.png", std::string(good.begin(), good.begin() + long(good.size() / 2)));
    r = run("sphere detect " + D + "/trunc.png");
    expect(r, 3, D + "/trunc.png: PNG could not be decoded: the file ends inside its image data (truncated)");
    expect_no_library_text(r);
    std::string bad(good.begin(), good.end());
    for (size_t k = 100; k < 200 && k < bad.size(); k++) bad[k] = 0;
    write(D + "/corrupt.png", bad);
    r = run("sphere detect " + D + "/corrupt.png");
    expect(r, 3, D + "/corrupt.png: PNG could not be decoded: its image data or a chunk is corrupt");
    expect_no_library_text(r);
    std::string t = tiff(16, 16, 1, true);
    t[8 + 2 + 12 * 3 + 8] = 7; // compression: JPEG, over bytes that are not
    write(D + "/jpeg.tif", t);
    r = run("sphere detect " + D + "/jpeg.tif");
    expect(r, 3, D + "/jpeg.tif: TIFF could not be decoded");
    expect_no_library_text(r);
}

// libpng's writer for the PNG kinds OpenCV cannot write (palette, 1-4 bit grey, grey + alpha, interlaced).
bool write_png(const std::string &path, uint32_t w, uint32_t h, int depth, int ctype, bool interlace,
               const std::vector<uint8_t> &rows, const std::vector<png_color> &palette, int trns = 0)
{
    std::vector<png_byte> alpha(size_t(std::max(trns, 1)));
    for (size_t i = 0; i < alpha.size(); i++) alpha[i] = png_byte(i * 7);
    const size_t rowbytes = rows.size() / h;
    std::vector<png_bytep> rp(h); // before setjmp: nothing with a destructor begins after it
    for (uint32_t y = 0; y < h; y++) rp[y] = const_cast<png_bytep>(rows.data() + y * rowbytes);
    FILE *fp = std::fopen(path.c_str(), "wb");
    if (!fp) return false;
    png_structp s = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
    png_infop info = png_create_info_struct(s);
    if (setjmp(png_jmpbuf(s))) {
        png_destroy_write_struct(&s, &info);
        std::fclose(fp);
        return false;
    }
    png_init_io(s, fp);
    png_set_IHDR(s, info, w, h, depth, ctype, interlace ? PNG_INTERLACE_ADAM7 : PNG_INTERLACE_NONE,
                 PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
    if (!palette.empty()) png_set_PLTE(s, info, palette.data(), int(palette.size()));
    if (trns > 0) png_set_tRNS(s, info, alpha.data(), trns, nullptr); // a palette's transparency
    png_write_info(s, info);
    png_write_image(s, rp.data());
    png_write_end(s, nullptr);
    png_destroy_write_struct(&s, &info);
    std::fclose(fp);
    return true;
}

// Every PNG kind decodes (through libpng, its messages silent) to the grey values OpenCV's decoder gives.
void test_png_kinds_match_opencv(void **)
{
    fs::create_directories(D);
    const uint32_t w = 37, h = 23;
    struct Kind {
        const char *name;
        int depth, ctype, samples;
        bool interlace;
        int trns = 0; // palette entries with a transparency (tRNS)
    };
    const Kind kinds[] = {{"g1", 1, PNG_COLOR_TYPE_GRAY, 1, false},
                          {"g2", 2, PNG_COLOR_TYPE_GRAY, 1, false},
                          {"g4", 4, PNG_COLOR_TYPE_GRAY, 1, false},
                          {"g8", 8, PNG_COLOR_TYPE_GRAY, 1, false},
                          {"g8i", 8, PNG_COLOR_TYPE_GRAY, 1, true},
                          {"g16", 16, PNG_COLOR_TYPE_GRAY, 1, false},
                          {"ga8", 8, PNG_COLOR_TYPE_GRAY_ALPHA, 2, false},
                          {"rgb8", 8, PNG_COLOR_TYPE_RGB, 3, false},
                          {"rgb16", 16, PNG_COLOR_TYPE_RGB, 3, true},
                          {"rgba8", 8, PNG_COLOR_TYPE_RGBA, 4, false},
                          {"pal8", 8, PNG_COLOR_TYPE_PALETTE, 1, false},
                          {"pal4", 4, PNG_COLOR_TYPE_PALETTE, 1, false},
                          {"pal8t", 8, PNG_COLOR_TYPE_PALETTE, 1, false, 10},
                          {"pal8t16", 8, PNG_COLOR_TYPE_PALETTE, 1, false, 16}};
    std::vector<png_color> pal(16);
    for (int i = 0; i < 16; i++) pal[size_t(i)] = {png_byte(i * 16), png_byte(255 - i * 9), png_byte(i * 5)};
    for (const Kind &k : kinds) {
        const size_t bits_row = size_t(w) * size_t(k.samples) * size_t(k.depth),
                     rowbytes = (bits_row + 7) / 8;
        std::vector<uint8_t> rows(rowbytes * h);
        for (size_t i = 0; i < rows.size(); i++) rows[i] = uint8_t((i * 131 + i / rowbytes * 17) & 0xFF);
        if (k.ctype == PNG_COLOR_TYPE_PALETTE && k.depth == 8)
            for (auto &b : rows) b &= 15; // within the palette
        const std::string path = D + "/kind_" + k.name + ".png";
        assert_true(write_png(path, w, h, k.depth, k.ctype, k.interlace, rows,
                              k.ctype == PNG_COLOR_TYPE_PALETTE ? pal : std::vector<png_color>{}, k.trns));
        const ballcal::Image img = ballcal::load_image(path);
        assert_int_equal(img.width, w);
        assert_int_equal(img.height, h);
        cv::Mat ref = cv::imread(path, cv::IMREAD_ANYDEPTH | cv::IMREAD_ANYCOLOR);
        assert_false(ref.empty());
        if (ref.channels() == 3) cv::cvtColor(ref, ref, cv::COLOR_BGR2GRAY);
        if (ref.channels() == 4) cv::cvtColor(ref, ref, cv::COLOR_BGRA2GRAY);
        if (ref.channels() == 2) { // grey + alpha: the grey samples
            std::vector<cv::Mat> ch;
            cv::split(ref, ch);
            ref = ch[0];
        }
        size_t differ = 0;
        for (uint32_t y = 0; y < h; y++)
            for (uint32_t x = 0; x < w; x++) {
                const uint32_t want = ref.depth() == CV_16U ? ref.at<uint16_t>(int(y), int(x))
                                                            : ref.at<uint8_t>(int(y), int(x));
                differ += img.at(x, y) != want;
            }
        if (differ) {
            print_error("%s: %zu pixels differ from OpenCV's decode\n", k.name, differ);
            fail();
        }
    }
}

// ---- 6: camera files -----------------------------------------------------------------------------------

void test_camera_files_cli(void **)
{
    fs::create_directories(D);
    const std::string K = "camera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n"
                          "   data: [ 1500., 0., 639.5, 0., 1500., 511.5, 0., 0., 1. ]\n";
    // was: a size of 0 switched the size check off (the 1280 x 1024 frame measured as a camera of 0 x 0)
    write(D + "/w0.yaml", "%YAML:1.0\n---\nimage_width: 0\nimage_height: 0\n" + K);
    expect(run("sphere detect " + P + ".png --camera " + D + "/w0.yaml"), 3,
           D + "/w0.yaml: image_width is 0: a camera's size is 1..65535 px");
    write(D + "/wonly.yaml", "%YAML:1.0\n---\nimage_width: 640\n" + K);
    expect(run("sphere detect " + P + ".png --camera " + D + "/wonly.yaml"), 3,
           D + "/wonly.yaml: image_width without image_height");
    // a flow-style matrix (was: "quote text that holds ':'")
    write(D + "/flow.yaml", "%YAML:1.0\n---\nimage_width: 1280\nimage_height: 1024\ncamera_matrix: {rows: 3, "
                            "cols: 3, dt: d, data: [ 1500., 0., 639.5, 0., 1500., 511.5, 0., 0., 1. ]}\n");
    expect(run("sphere detect " + P + ".png --camera " + D + "/flow.yaml"), 3,
           D + "/flow.yaml: line 5: a flow-style mapping ('{ ... }') is not read: write a matrix as OpenCV's "
               "FileStorage does");
    // a byte order mark (was: "the first line must be %YAML:1.0"): read
    std::ifstream cam(P + ".camera.yaml");
    const std::string yaml((std::istreambuf_iterator<char>(cam)), std::istreambuf_iterator<char>());
    write(D + "/bom.yaml", "\xEF\xBB\xBF" + yaml);
    const Run a = run("sphere detect " + P + ".png --camera " + D + "/bom.yaml --json");
    const Run b = run("sphere detect " + P + ".png --camera " + P + ".camera.yaml --json");
    assert_int_equal(a.code, 0);
    assert_true(a.out == b.out);
    // XML, as OpenCV writes it (was: refused, "the first line must be %YAML:1.0"): the same camera
    {
        cv::FileStorage fs(D + "/cam.xml", cv::FileStorage::WRITE);
        fs << "image_width" << 1280 << "image_height" << 1024;
        fs << "camera_matrix" << (cv::Mat_<double>(3, 3) << 1500, 0, 639.5, 0, 1500, 511.5, 0, 0, 1);
        fs << "distortion_coefficients" << cv::Mat(cv::Mat::zeros(1, 5, CV_64F));
    }
    const Run x = run("sphere detect " + P + ".png --camera " + D + "/cam.xml --json");
    assert_int_equal(x.code, 0);
    assert_true(x.out == b.out);
    {
        cv::FileStorage fs(D + "/cam640.xml", cv::FileStorage::WRITE);
        fs << "image_width" << 640 << "image_height" << 480;
        fs << "camera_matrix" << (cv::Mat_<double>(3, 3) << 800, 0, 319.5, 0, 800, 239.5, 0, 0, 1);
    }
    expect(run("sphere detect " + P + ".png --camera " + D + "/cam640.xml"), 3,
           "image is 1280x1024 but the camera (" + D + "/cam640.xml) is 640x480");
}

// ---- 7: what text mode shows; numbers to their digits --------------------------------------------------

void test_text_and_numbers(void **)
{
    const std::string cam = " --camera " + P + ".camera.yaml";
    // --radius-mm: the 3D centre in the table (was: nothing of it)
    const Run t = run("sphere detect " + P + ".png" + cam + " --radius-mm 25");
    const Run j = run("sphere detect " + P + ".png" + cam + " --radius-mm 25 --json");
    expect(t, 0, "x_mm       y_mm       z_mm  flags");
    const nlohmann::json rec = nlohmann::json::parse(j.out);
    char z[32];
    std::snprintf(z, sizeof z, "%.3f", rec["spheres"][0]["center_mm"][2].get<double>());
    expect(t, 0, z);
    // the record's numbers: the shortest decimals of the core's Q16 values (was: 589.3500671386719), each
    // reading back as the same Q16 value as the engine's
    const std::regex noise("[0-9]\\.[0-9]{7,}");
    if (std::regex_search(j.out, noise)) {
        print_error("a number with more than 6 decimals: %s\n", j.out.c_str());
        fail();
    }
    ballcal::DetectSettings s;
    s.camera = P + ".camera.yaml";
    s.radius_mm = 25;
    ballcal::Detector det(ballcal::make_detect_config(s));
    ballcal::Image img = ballcal::load_image(P + ".png");
    const ballcal::FrameReport r = det.measure(img, P + ".png");
    assert_true(r.record == rec);
    for (size_t k = 0; k < r.fo.spheres.size(); k++) {
        const auto &sp = r.fo.spheres[k];
        const auto &js = rec["spheres"][k];
        const std::pair<double, double> pairs[] = {{sp.u, js["u"].get<double>()},
                                                   {sp.v, js["v"].get<double>()},
                                                   {sp.ea, js["ellipse"]["a"].get<double>()},
                                                   {sp.center_mm[2], js["center_mm"][2].get<double>()}};
        for (const auto &[want, got] : pairs)
            assert_true(std::llround(want * 65536) == std::llround(got * 65536));
    }
    assert_true(ballcal::record_value(589.3500671386719) == 589.35007);
    assert_true(ballcal::record_value(0.020294189453125) == 0.0203);
    assert_true(ballcal::record_value(-60.83796691894531) == -60.83797);
    // --wand: the ball names and the bar's length in the table
    const std::string w = D + "/wand";
    fs::remove_all(w);
    expect(run("sphere wand-simulate -o " + w +
               " --cameras 2 --frames 1 --heldout 0 --width 480 --height 360 --f 520 --distance-mm 800"),
           0, "");
    const Run wt =
        run("sphere detect " + w + "/cam0 --camera " + w + "/cam0.truth.yaml --wand " + w + "/wand.json");
    const Run wj = run("sphere detect " + w + "/cam0 --camera " + w + "/cam0.truth.yaml --wand " + w +
                       "/wand.json --json");
    expect(wt, 0, "z_mm  ball      flags");
    const nlohmann::json wr = nlohmann::json::parse(wj.out);
    assert_true(wr["wand"]["found"].get<bool>());
    char len[64];
    std::snprintf(len, sizeof len, "A-B %.3f mm", wr["wand"]["lengths_mm"][0].get<double>());
    expect(wt, 0, len);
    const int a = wr["wand"]["balls"][0]["sphere"], bb = wr["wand"]["balls"][1]["sphere"];
    expect(wt, 0, "wand: A #" + std::to_string(a) + ", B #" + std::to_string(bb));
    fs::remove_all(w);
    // a study's progress lines: numbers to 3 digits (was: "image radius, px=5.000000")
    const Run sim = run("sphere simulate --grid 5 --out " + D + "/sim");
    expect(sim, 0, "exact model worst ");
    expect_absent(sim, "000000");
}

} // namespace

int main()
{
    const CMUnitTest tests[] = {
        cmocka_unit_test(test_threshold_and_maxval),
        cmocka_unit_test(test_tiff_pages_and_folder_entries),
        cmocka_unit_test(test_overlay_dir_refused),
        cmocka_unit_test(test_names_escaped),
        cmocka_unit_test(test_image_headers_and_library_text),
        cmocka_unit_test(test_png_kinds_match_opencv),
        cmocka_unit_test(test_camera_files_cli),
        cmocka_unit_test(test_text_and_numbers),
    };
    return cmocka_run_group_tests_name("files", tests, nullptr, nullptr);
}
