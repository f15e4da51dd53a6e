// libballcal's C API as a caller meets it (issue 36, part C): options and frames that are wrong are
// refused with a status and a message that names the option or argument in the API's words (radius_mm,
// stride_bytes: never a command-line flag) and the range it must be in; and the command line keeps its
// flags, since both go through one check of the settings (sphere/detector.cpp: check_settings).
#include <array>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>
#include <sys/wait.h>

#include "api/ballcal.h"
#include "common/image_io.h"
#include "host_test_util.h"

namespace
{

const std::string CAM = "tests/data/povray/spheres_a.camera.yaml"; // 1280 x 1024
const std::string DIR = "build/test/capi";

// ballcal_detector_new refuses `options`: returns its message, which must contain every needle and no
// command-line flag.
void refused(const std::string &options, std::initializer_list<const char *> needles)
{
    char err[512] = "";
    ballcal_detector *d = ballcal_detector_new(options.c_str(), err, sizeof err);
    if (d) {
        ballcal_detector_free(d);
        print_error("options %s were taken (expected '%s')\n", options.c_str(), *needles.begin());
        fail();
    }
    for (const char *n : needles)
        if (!std::strstr(err, n)) {
            print_error("options %s: message '%s' does not mention '%s'\n", options.c_str(), err, n);
            fail();
        }
    if (std::strstr(err, "--")) {
        print_error("options %s: message '%s' cites a command-line flag\n", options.c_str(), err);
        fail();
    }
}

ballcal_detector *made(const std::string &options)
{
    char err[512] = "";
    ballcal_detector *d = ballcal_detector_new(options.c_str(), err, sizeof err);
    if (!d) {
        print_error("options %s refused: %s\n", options.c_str(), err);
        fail();
    }
    return d;
}

// The last call on d returned `status`, with a message holding `needle` and no command-line flag.
void status_is(ballcal_detector *d, int got, int status, const char *needle)
{
    const char *e = ballcal_last_error(d);
    if (got != status || !std::strstr(e, needle) || std::strstr(e, "--")) {
        print_error("status %d (expected %d), message '%s' (expected to mention '%s', no flag)\n", got,
                    status, e, needle);
        fail();
    }
}

void test_options_refused_by_name(void **)
{
    const std::string cam = "\"camera\": \"" + CAM + "\"";
    // the shared JSON reader refuses a key given twice (which one was meant?)
    refused("{" + cam + ", " + cam + "}", {"options: key 'camera' appears twice"});
    refused("{\"radius_mm\": 15, \"radius_mm\": 10, " + cam + "}", {"key 'radius_mm' appears twice"});
    // numbers are checked as given, before any conversion: 12.7 bits was measured as 12
    refused("{\"bits\": 12.7}", {"bits: 12.7 is not a whole number in [8, 16] (0: from the data)"});
    refused("{\"bits\": 1e12}", {"bits: 1000000000000 is not a whole number in [8, 16]"});
    refused("{\"bits\": 7}", {"bits: 7 is not a whole number in [8, 16]"});
    refused("{" + cam + ", \"radius_mm\": -5}", {"radius_mm: -5 is outside [0, 10000] mm (0: no 3D centre)"});
    refused("{" + cam + ", \"radius_mm\": 1e5}", {"radius_mm: 100000 is outside [0, 10000] mm"});
    refused("{\"min_contrast\": -5}", {"min_contrast: -5 is not a whole number in [0, 255] DN"});
    refused("{\"min_contrast\": 20.5}", {"min_contrast: 20.5 is not a whole number in [0, 255] DN"});
    refused("{\"min_contrast\": 256}", {"min_contrast: 256 is not a whole number in [0, 255] DN"});
    // the settings that depend on each other, in the API's words
    refused("{\"correction\": \"exact\"}",
            {"correction exact needs a camera (camera CAM.yaml or a camera in params)"});
    refused("{\"radius_mm\": 15}",
            {"radius_mm gives the 3D centre of the exact correction, and the correction is none: it needs "
             "camera CAM.yaml (and correction exact"});
    // a camera given, the correction none: the correction is the cause, not the camera
    refused("{" + cam + ", \"correction\": \"none\", \"radius_mm\": 15}",
            {"radius_mm gives the 3D centre of the exact correction, and the correction is none (correction): "
             "give correction exact"});
    refused("{\"refine\": \"photometric\"}",
            {"refine photometric needs camera CAM.yaml and exact correction"});
    refused("{\"wand\": \"W.json\"}", {"wand names the balls by their 3D centres: it needs camera CAM.yaml"});
    refused("{" + cam + ", \"wand\": \"W.json\", \"radius_mm\": 15}",
            {"wand gives each ball its own radius from WAND.json: leave out radius_mm"});
    refused("{\"engine\": \"double\"}", {"engine must be fixed or float, not 'double'"});
    refused("{\"polarity\": \"light\"}", {"polarity must be auto, bright or dark, not 'light'"});
    refused("{\"correction\": \"cone\"}", {"correction must be exact, poly or none, not 'cone'"});
    // the same numbers in range are taken (a whole number written as a double too)
    ballcal_detector_free(made("{" + cam + ", \"radius_mm\": 15, \"bits\": 12.0, \"min_contrast\": 0}"));
    ballcal_detector_free(made("{\"bits\": 0, \"min_contrast\": -1, \"radius_mm\": 0}"));
}

void test_frames_refused_by_name(void **)
{
    ballcal_detector *d = made("");
    ballcal_sphere out[4];
    size_t n = 99;
    // 12-bit data in 16-bit words, one pixel above 12 bits: the core would measure wrapped garbage
    const uint32_t w = 64, h = 64;
    std::vector<uint16_t> px(size_t(w) * h, 100);
    px[3 * w + 5] = 5000;
    status_is(d, ballcal_detect(d, px.data(), w, h, 2 * w, 12, nullptr, out, 4, &n), BALLCAL_ERR_INPUT,
              "frame: pixel (5, 3) is 5000, above bits 12 (max 4095)");
    assert_int_equal(n, 99); // nothing measured
    // rows an odd number of bytes apart are read too (the pixel named is the same)
    std::vector<uint8_t> odd(size_t(2 * w + 1) * h, 0);
    for (uint32_t y = 0; y < h; y++)
        for (uint32_t x = 0; x < w; x++) std::memcpy(&odd[y * (2 * w + 1) + 2 * x], &px[y * w + x], 2);
    status_is(d, ballcal_detect(d, odd.data(), w, h, 2 * w + 1, 12, "odd", out, 4, &n), BALLCAL_ERR_INPUT,
              "odd: pixel (5, 3) is 5000, above bits 12");
    // within 13 bits the same frame is measured (no sphere in it)
    assert_int_equal(ballcal_detect(d, px.data(), w, h, 2 * w, 13, nullptr, out, 4, &n), BALLCAL_OK);
    assert_int_equal(n, 0);
    assert_string_equal(ballcal_last_error(d), "");
    // a stride the core's 32 bits cannot hold is refused by name, never truncated (2^32 was read as 0, 2^33
    // was called "below the row's 640 bytes"); nothing is read
    std::vector<uint8_t> f8(size_t(640) * 480, 0);
    if (sizeof(size_t) > 4) {
        const size_t s32 = size_t(1) << 32, s33 = size_t(1) << 33;
        status_is(d, ballcal_detect(d, f8.data(), 640, 480, s32, 8, nullptr, out, 4, &n), BALLCAL_ERR_USAGE,
                  "stride_bytes 4294967296 is above 4294967295, the most the core's 32-bit row stride holds");
        status_is(d, ballcal_detect(d, f8.data(), 640, 480, s33, 8, nullptr, out, 4, &n), BALLCAL_ERR_USAGE,
                  "stride_bytes 8589934592 is above 4294967295");
    }
    status_is(d, ballcal_detect(d, f8.data(), 640, 480, 100, 8, nullptr, out, 4, &n), BALLCAL_ERR_USAGE,
              "stride_bytes 100 is below the row's 640 bytes (width 640 x 1)");
    status_is(d, ballcal_detect(d, f8.data(), 320, 480, 639, 16, nullptr, out, 4, &n), BALLCAL_ERR_USAGE,
              "stride_bytes 639 is below the row's 640 bytes (width 320 x 2)");
    status_is(d, ballcal_detect(d, f8.data(), 0, 480, 640, 8, nullptr, out, 4, &n), BALLCAL_ERR_INPUT,
              "frame: 0x480 is an empty frame");
    status_is(d, ballcal_detect(d, f8.data(), 4, 480, 640, 8, nullptr, out, 4, &n), BALLCAL_ERR_INPUT,
              "frame: frame 4x480 is outside 8x8..");
    status_is(d, ballcal_detect(d, f8.data(), 640, 480, 640, 7, nullptr, out, 4, &n), BALLCAL_ERR_USAGE,
              "bits must be 8 (8-bit pixels) or 9..16 (16-bit words), not 7");
    ballcal_detector_free(d);

    // the camera's size, named
    d = made("{\"camera\": \"" + CAM + "\"}");
    const std::string size_msg = "small: image is 64x64 but the camera (" + CAM + ") is 1280x1024";
    status_is(d, ballcal_detect(d, px.data(), w, h, 2 * w, 16, "small", out, 4, &n), BALLCAL_ERR_INPUT,
              size_msg.c_str());
    ballcal_detector_free(d);

    // a file read with the options' bits: the file reader's check in the API's words
    std::filesystem::create_directories(DIR);
    ballcal::Image img;
    img.width = w;
    img.height = h;
    img.bits = 16;
    img.data.resize(px.size() * 2);
    std::memcpy(img.data.data(), px.data(), img.data.size());
    const std::string pgm = DIR + "/f16.pgm";
    ballcal::save_pgm(pgm, img);
    d = made("{\"bits\": 8}");
    status_is(d, ballcal_detect_file(d, pgm.c_str(), out, 4, &n), BALLCAL_ERR_INPUT,
              "f16.pgm: is 16-bit storage; bits must be 9..16, not 8");
    ballcal_detector_free(d);
    d = made("{\"bits\": 12}");
    status_is(d, ballcal_detect_file(d, pgm.c_str(), out, 4, &n), BALLCAL_ERR_INPUT,
              "f16.pgm: pixel (5, 3) is 5000, above bits 12 (max 4095)");
    ballcal_detector_free(d);
}

// The command line goes through the same check and keeps its own words.
void test_cli_keeps_its_flags(void **)
{
    const std::string cmd =
        "build/test/ballcal sphere detect tests/data/povray/spheres_a.png --correction exact 2>&1";
    FILE *p = popen(cmd.c_str(), "r");
    assert_non_null(p);
    std::string out;
    std::array<char, 4096> buf;
    size_t k;
    while ((k = fread(buf.data(), 1, buf.size(), p)) > 0) out.append(buf.data(), k);
    const int st = pclose(p);
    assert_true(WIFEXITED(st));
    assert_int_equal(WEXITSTATUS(st), 2);
    if (out.find("--correction exact needs a camera (--camera CAM.yaml or a camera in --params)") ==
        std::string::npos) {
        print_error("output: %s\n", out.c_str());
        fail();
    }
}

} // namespace

int main()
{
    const CMUnitTest tests[] = {
        cmocka_unit_test(test_options_refused_by_name),
        cmocka_unit_test(test_frames_refused_by_name),
        cmocka_unit_test(test_cli_keeps_its_flags),
    };
    return cmocka_run_group_tests_name("capi", tests, nullptr, nullptr);
}
