// libballcal's C API as a caller meets it (issue 36, part C): options and frames that are wrong are
// refused with a status and a message that names the option or argument in the API's words (radius_mm,
// stride_bytes: never a command-line flag) and the range it must be in; and the command line keeps its
// flags, since both go through one check of the settings (sphere/detector.cpp: check_settings).
#include <array>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <string>
#include <vector>
#include <sys/wait.h>

#include <nlohmann/json.hpp>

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

// Every file under dir, by its path relative to dir, with its bytes.
std::map<std::string, std::string> files_of(const std::string &dir)
{
    std::map<std::string, std::string> m;
    for (const auto &e : std::filesystem::recursive_directory_iterator(dir))
        if (e.is_regular_file()) {
            std::ifstream in(e.path(), std::ios::binary);
            m[std::filesystem::relative(e.path(), dir).string()] =
                std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
        }
    return m;
}

// The command line's stdout alone (stderr to DIR/cli.err), and its exit code.
Run stdout_of(const std::string &args)
{
    return run_shell("build/test/ballcal " + args + " 2> " + DIR + "/cli.err");
}

// A calibration through the C API against the same command typed at the command line: the JSON it returns
// is what --json prints (without the newline), and the output folder holds the same files, byte for byte.
// cli_args names its outputs under `out` (a folder, made empty before each run).
template <class F> std::string same_as_cli(const std::string &cli_args, const std::string &out, F api)
{
    std::filesystem::remove_all(out);
    std::filesystem::create_directories(out);
    const Run r = stdout_of(cli_args + " --json");
    if (r.code != 0) {
        print_error("ballcal %s: exit %d\n%s\n", cli_args.c_str(), r.code, r.out.c_str());
        fail();
    }
    const std::map<std::string, std::string> cli_files = files_of(out);
    std::filesystem::remove_all(out);
    std::filesystem::create_directories(out);
    char err[512] = "";
    char *json = nullptr;
    const int rc = api(&json, err, sizeof err);
    if (rc != BALLCAL_OK) {
        print_error("the API refused what the CLI took (%d): %s\n", rc, err);
        fail();
    }
    assert_non_null(json);
    const std::string got = std::string(json) + "\n";
    ballcal_free(json);
    if (got != r.out) {
        std::ofstream(DIR + "/api.json") << got;
        std::ofstream(DIR + "/cli.json") << r.out;
        print_error("the API's JSON (%zu bytes) differs from the CLI's (%zu): %s/api.json, cli.json\n", got.size(),
                    r.out.size(), DIR.c_str());
        fail();
    }
    const std::map<std::string, std::string> api_files = files_of(out);
    assert_true(cli_files.size() >= 2);
    assert_int_equal(api_files.size(), cli_files.size());
    for (const auto &kv : cli_files) {
        const auto it = api_files.find(kv.first);
        if (it == api_files.end() || it->second != kv.second) {
            print_error("%s: %s\n", kv.first.c_str(), it == api_files.end() ? "not written" : "differs");
            fail();
        }
    }
    print_message("      %s: the same %zu bytes of JSON and %zu files\n", cli_args.c_str(), got.size(),
                  cli_files.size());
    return got;
}

// Frames in memory, held for ballcal_calibrate_in_memory: each image a file names, read, by the name given.
struct Held {
    std::vector<ballcal::Image> images;
    std::vector<std::string> names;
    std::vector<ballcal_image> table() const
    {
        std::vector<ballcal_image> t;
        for (size_t i = 0; i < images.size(); i++) {
            const ballcal::Image &im = images[i];
            t.push_back({names[i].c_str(), im.data.data(), im.width, im.height,
                         size_t(im.width) * (im.bits == 8 ? 1 : 2), im.bits});
        }
        return t;
    }
    void add(const std::string &path)
    {
        images.push_back(ballcal::load_image(path));
        names.push_back(path);
    }
};

// One in-memory calibration against the file-based call: the same report but for the input's name
// ("rig", "wand" or "frames" where the file's path stood, at the JSON pointer name_at).
void same_in_memory(const char *kind, const std::string &file, const nlohmann::json &input, const Held &held,
                    const std::string &options, const char *name_at, const std::string &reference)
{
    char err[512] = "";
    char *mem = nullptr;
    const std::vector<ballcal_image> t = held.table();
    const int rc = ballcal_calibrate_in_memory(kind, input.dump().c_str(), t.data(), t.size(), options.c_str(), &mem,
                                               err, sizeof err);
    if (rc != BALLCAL_OK) {
        print_error("%s in memory refused (%d): %s\n", kind, rc, err);
        fail();
    }
    nlohmann::json got = nlohmann::json::parse(mem);
    const nlohmann::json::json_pointer at(name_at);
    const std::string k = kind;
    assert_string_equal(got.at(at).get<std::string>().c_str(), k == "camera" ? "rig" : k == "wand" ? "wand" : "frames");
    got[at] = file;
    if (got.dump() + "\n" != reference) {
        std::ofstream(DIR + "/mem.json") << mem;
        std::ofstream(DIR + "/file.json") << reference;
        print_error("%s in memory differs from the file-based call: %s/mem.json, file.json\n", kind, DIR.c_str());
        fail();
    }
    print_message("      %s in memory: %zu images, the file-based report (%zu bytes)\n", kind, t.size(),
                  reference.size());
    ballcal_free(mem);
}

// issue 37: the calibrations on frames in memory (the RIG.json with its positions inline, WAND.json,
// FRAMES.json with its pattern inline, each image at the full path the file-based call gives it), with the
// options of the file-based calls whose reports are `cam_report`, `wnd` and `lsc`.
void calibrations_in_memory(const std::string &d, const std::string &cam_opts, const std::string &cam_report,
                            const std::string &wnd_opts, const std::string &wnd, const std::string &lsc_opts,
                            const std::string &lsc)
{
    nlohmann::json rig = nlohmann::json::parse(std::ifstream(d + "/rig/rig.json"));
    Held held;
    for (auto &cam : rig["cameras"]) {
        std::ifstream csv(d + "/rig/" + cam["positions"].get<std::string>());
        std::string line;
        std::getline(csv, line); // the header
        nlohmann::json rows = nlohmann::json::array();
        while (std::getline(csv, line)) {
            if (line.empty()) continue;
            std::vector<std::string> cells;
            for (size_t a = 0, b; a <= line.size(); a = b + 1) {
                b = line.find(',', a);
                if (b == std::string::npos) b = line.size();
                cells.push_back(line.substr(a, b - a));
            }
            const std::string path = d + "/rig/" + cells[0];
            rows.push_back({path, std::stod(cells[1]), std::stod(cells[2]), std::stod(cells[3])});
            held.add(path);
        }
        cam["positions"] = rows;
    }
    same_in_memory("camera", d + "/rig/rig.json", rig, held, cam_opts, "/rig", cam_report);
    // a name the input gives and the images do not hold: refused naming it, no file read in its place
    Held less = held;
    less.images.pop_back();
    less.names.pop_back();
    const std::vector<ballcal_image> t = less.table();
    char err[512] = "";
    char *json = nullptr;
    assert_int_equal(ballcal_calibrate_in_memory("camera", rig.dump().c_str(), t.data(), t.size(), nullptr, &json, err,
                                                 sizeof err),
                     BALLCAL_ERR_INPUT);
    assert_non_null(std::strstr(err, (held.names.back() + ": is not among the").c_str()));
    std::vector<ballcal_image> bad = held.table();
    bad[0].bits = 7;
    assert_int_equal(ballcal_calibrate_in_memory("camera", rig.dump().c_str(), bad.data(), bad.size(), nullptr, &json,
                                                 err, sizeof err),
                     BALLCAL_ERR_USAGE);
    assert_non_null(std::strstr(err, "images[0] ("));
    // 16-bit words holding 12 bits: taken as such (the image checks pass; one pixel above 12 bits is refused
    // naming it), and a NULL name is the caller's error
    std::vector<uint16_t> words(size_t(held.images[0].width) * held.images[0].height, 100);
    words[5] = 4096;
    bad = held.table();
    bad[0].pixels = words.data();
    bad[0].stride_bytes = size_t(held.images[0].width) * 2;
    bad[0].bits = 12;
    assert_int_equal(ballcal_calibrate_in_memory("camera", rig.dump().c_str(), bad.data(), bad.size(), nullptr, &json,
                                                 err, sizeof err),
                     BALLCAL_ERR_INPUT);
    if (!std::strstr(err, "images[0] (") || !std::strstr(err, "4096")) {
        print_error("a 12-bit frame with a pixel of 4096: '%s'\n", err);
        fail();
    }
    bad = held.table();
    bad[1].name = nullptr;
    assert_int_equal(ballcal_calibrate_in_memory("camera", rig.dump().c_str(), bad.data(), bad.size(), nullptr, &json,
                                                 err, sizeof err),
                     BALLCAL_ERR_USAGE);
    assert_string_equal(err, "images[1]: name is NULL or empty");
    assert_int_equal(ballcal_calibrate_in_memory("stage", "{}", bad.data(), 1, nullptr, &json, err, sizeof err),
                     BALLCAL_ERR_USAGE);
    assert_string_equal(err, "kind must be camera, wand or linescan");

    nlohmann::json wand = nlohmann::json::parse(std::ifstream(d + "/wand/wand.json"));
    Held wheld;
    for (const char *key : {"frames", "check_frames"})
        if (wand.contains(key))
            for (auto &fr : wand[key])
                for (auto &kv : fr["images"].items()) {
                    const std::string path = d + "/wand/" + kv.value().get<std::string>();
                    kv.value() = path;
                    wheld.add(path);
                }
    same_in_memory("wand", d + "/wand/wand.json", wand, wheld, wnd_opts, "/wand", wnd);

    nlohmann::json frames = nlohmann::json::parse(std::ifstream(d + "/ls/frames.json"));
    frames["pattern"] = nlohmann::json::parse(std::ifstream(d + "/ls/" + frames["pattern"].get<std::string>()));
    Held lheld;
    for (auto &fr : frames["frames"]) {
        const std::string path = d + "/ls/" + fr["image"].get<std::string>();
        fr["image"] = path;
        lheld.add(path);
    }
    same_in_memory("linescan", d + "/ls/frames.json", frames, lheld, lsc_opts, "/inputs/frames_json", lsc);
}

// issue 37: the calibrations are library calls; the CLI is one caller of them.
void test_calibrations_equal_the_cli(void **)
{
    const std::string d = DIR + "/cal";
    std::filesystem::remove_all(d);
    std::filesystem::create_directories(d);
    expect(run("sphere rig-simulate -o " + d + "/rig --cameras 1 --positions 8 --heldout 3"), 0, ""); // the stereo files: the wand's
    const std::string cam_opts = "{\"out\": \"" + d + "/cam_out\", \"truth\": \"" + d +
                                 "/rig/truth.json\", \"compare_opencv\": true}";
    const std::string cam = same_as_cli(
        "sphere calibrate-camera " + d + "/rig/rig.json --truth " + d + "/rig/truth.json --compare-opencv -o " + d +
            "/cam_out",
        d + "/cam_out", [&](char **json, char *err, size_t n) {
            return ballcal_calibrate_camera((d + "/rig/rig.json").c_str(), cam_opts.c_str(), json, err, n);
        });
    expect(run("sphere wand-simulate -o " + d + "/wand --cameras 2 --separation-deg 40 --frames 12 --heldout 2 "
               "--width 480 --height 360 --f 520"),
           0, "");
    const std::string wnd_opts =
        "{\"out\": \"" + d + "/wand_out\", \"truth\": \"" + d + "/wand/truth.json\", \"axis\": [0, 5]}";
    const std::string wnd = same_as_cli(
        "sphere calibrate-wand " + d + "/wand/wand.json --truth " + d + "/wand/truth.json --axis 0,5 -o " + d +
            "/wand_out",
        d + "/wand_out", [&](char **json, char *err, size_t n) {
            return ballcal_calibrate_wand((d + "/wand/wand.json").c_str(), wnd_opts.c_str(), json, err, n);
        });
    expect(run("linescan simulate -o " + d + "/ls --noise 1"), 0, "");
    const std::string lsc_opts = "{\"out\": \"" + d + "/ls_out/model.json\", \"plot\": \"" + d +
                                 "/ls_out/u.png\", \"features\": \"paper\"}";
    const std::string lsc = same_as_cli(
        "linescan calibrate " + d + "/ls/frames.json --features paper -o " + d + "/ls_out/model.json --plot " + d +
            "/ls_out/u.png",
        d + "/ls_out", [&](char **json, char *err, size_t n) {
            return ballcal_calibrate_linescan((d + "/ls/frames.json").c_str(), lsc_opts.c_str(), json, err, n);
        });
    // refusals: the options by the API's names, the inputs by the file's
    auto refuses = [](int got, int want, const char *err, const char *needle) {
        if (got != want || !std::strstr(err, needle) || std::strstr(err, "--")) {
            print_error("status %d (expected %d), message '%s' (expected '%s', no flag)\n", got, want, err, needle);
            fail();
        }
    };
    char err[512];
    char *json = reinterpret_cast<char *>(1);
    refuses(ballcal_calibrate_camera((d + "/rig/rig.json").c_str(), "{\"max_rms\": 1}", &json, err, sizeof err),
            BALLCAL_ERR_USAGE, err, "options: unknown key 'max_rms' (out, truth, compare_opencv, max_rms_px)");
    assert_null(json);
    refuses(ballcal_calibrate_camera((d + "/rig/rig.json").c_str(), "{\"max_rms_px\": 0}", &json, err, sizeof err),
            BALLCAL_ERR_USAGE, err, "options: max_rms_px must be a number in 0.001..1000");
    refuses(ballcal_calibrate_wand((d + "/wand/wand.json").c_str(), "{\"axis\": [1]}", &json, err, sizeof err),
            BALLCAL_ERR_USAGE, err, "options: axis must be two frame numbers [F1, F2]");
    refuses(ballcal_calibrate_wand((d + "/wand/wand.json").c_str(), "{\"axis\": [3, 3]}", &json, err, sizeof err),
            BALLCAL_ERR_INPUT, err, "axis: F1 and F2 are both frame 3");
    refuses(ballcal_calibrate_camera((d + "/none.json").c_str(), nullptr, &json, err, sizeof err), BALLCAL_ERR_INPUT,
            err, "none.json");
    refuses(ballcal_calibrate_linescan((d + "/ls/frames.json").c_str(), "{\"features\": \"wang\"}", &json, err,
                                       sizeof err),
            BALLCAL_ERR_USAGE, err, "options: features must be one of exact, paper");
    refuses(ballcal_calibrate_camera(nullptr, nullptr, &json, err, sizeof err), BALLCAL_ERR_USAGE, err,
            "rig_json is NULL");
    assert_null(json);
    calibrations_in_memory(d, cam_opts, cam, wnd_opts, wnd, lsc_opts, lsc);
}

} // namespace

int main()
{
    const CMUnitTest tests[] = {
        cmocka_unit_test(test_options_refused_by_name),
        cmocka_unit_test(test_frames_refused_by_name),
        cmocka_unit_test(test_cli_keeps_its_flags),
        cmocka_unit_test(test_calibrations_equal_the_cli),
    };
    return cmocka_run_group_tests_name("capi", tests, nullptr, nullptr);
}
