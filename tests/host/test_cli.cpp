// The command line as a user meets it: exit codes scripts can test, and
// messages that name the input and the problem (docs/robustness.md).
#include <array>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <utility>
#include <vector>
#include <sys/wait.h>

#include <nlohmann/json.hpp>

#include "host_test_util.h"
#include "common/image_io.h"
#include "sphere/detector.h"

#include <opencv2/imgcodecs.hpp>

namespace
{

const std::string P = "tests/data/povray/spheres_a";

void test_bad_inputs_exit_3_naming_the_input(void **)
{
    std::ofstream("build/test/not_an_image.txt") << "hello\n";
    expect(run("sphere detect build/test/not_an_image.txt"), 3,
           "build/test/not_an_image.txt: unknown image format");
    // a device is refused at once, not read without end
    expect(run("sphere detect /dev/zero"), 3, "/dev/zero: cannot open (not a regular file");
    // so is a device given as any other input file (every reader goes through read_input_file)
    expect(run("sphere detect tests/data/povray/spheres_a.png --params /dev/zero"), 3,
           "/dev/zero: cannot open (not a regular file");
    expect(run("sphere detect tests/data/povray/spheres_a.png --camera /dev/zero"), 3,
           "/dev/zero: cannot open (not a regular file");
    expect(run("sphere fit-correction /dev/zero --principal 695.5,519.5 -o build/test/never.json"), 3,
           "/dev/zero: cannot open (not a regular file");
    std::ofstream("build/test/short.pgm") << "P5\n100 100\n255\n";
    expect(run("sphere detect build/test/short.pgm"), 3, "build/test/short.pgm: PGM raster truncated");
    std::ofstream("build/test/cam_small.yaml")
        << "%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\ncamera_matrix: !!opencv-matrix\n   rows: "
           "3\n   cols: 3\n"
           "   dt: d\n   data: [ 800., 0., 319.5, 0., 800., 239.5, 0., 0., 1. ]\n";
    expect(run("sphere detect " + P + ".png --camera build/test/cam_small.yaml"), 3,
           "image is 1280x1024 but the camera (build/test/cam_small.yaml) is 640x480");
    std::ofstream("build/test/nan.json")
        << R"({"format":"ballcal-params","version":1,"sphere_radius_mm":1e999})";
    expect(run("sphere detect " + P + ".png --params build/test/nan.json"), 3, "build/test/nan.json");
    std::ofstream("build/test/big.json")
        << R"({"format":"ballcal-params","version":1,"poly":{"principal":[0,0],"a":[1e9,0,0,0,0,0],"b":[0,0,0,0,0,0]}})";
    expect(run("sphere detect " + P + ".png --params build/test/big.json"), 3,
           "outside the fixed-point range");
    std::ofstream("build/test/five.csv")
        << "u_ideal,v_ideal,u_measured,v_measured\n1,1,1,1\n2,2,2,2\n3,3,3,3\n4,4,4,4\n5,5,5,5\n";
    expect(run("sphere fit-correction build/test/five.csv --principal 0,0 -o build/test/out.json"), 3,
           "needs at least 6");
    expect(run("sphere detect " + P + ".png --correction exact"), 2, "needs a camera");
}

void test_json_output_and_help(void **)
{
    const Run r = run("sphere detect " + P + ".png --camera " + P + ".camera.yaml --json");
    assert_int_equal(r.code, 0);
    const nlohmann::json j = nlohmann::json::parse(r.out);
    assert_int_equal(j["spheres"].size(), 10);
    for (const char *k : {"u", "v", "u_undistorted", "v_undistorted", "ellipse", "edge_points",
                          "arc_coverage_deg", "fit_rms_px", "flags"})
        assert_true(j["spheres"][0].contains(k));
    // every command has a --help, and the top-level help names every one (issue 22: it omitted half)
    const Run top = run("--help");
    const std::pair<const char *, std::vector<const char *>> groups[] = {
        {"sphere",
         {"detect", "render", "score", "bench", "accuracy", "simulate", "sensitivity", "fit-correction",
          "workflow-demo", "ideal", "calibrate-camera", "rig-simulate", "rig-study", "wand-simulate",
          "calibrate-wand", "wand-study"}},
        {"linescan", {"calibrate", "project", "simulate", "study", "acquire", "score"}},
        {"board", {"info", "stats", "read", "flash", "reset", "trigger", "stream", "session"}}};
    for (const auto &g : groups) {
        const size_t line = top.out.find(std::string("  ") + g.first + " ");
        assert_true(line != std::string::npos);
        const std::string desc = top.out.substr(line, top.out.find('\n', line) - line);
        for (const char *c : g.second) {
            expect(run(std::string(g.first) + " " + c + " --help"), 0, "Usage");
            if (desc.find(c) == std::string::npos) {
                print_error("the top-level help omits '%s %s': %s\n", g.first, c, desc.c_str());
                fail();
            }
        }
    }
}

void test_bit_depth_and_reasons(void **)
{
    // The POV-Ray sample as a Mono12 camera would write it: 12-bit data in a PGM of maxval 65535.
    ballcal::Image img = ballcal::load_image(P + ".png"), deep = img;
    deep.bits = 16;
    deep.data.assign(size_t(img.width) * img.height * 2, 0);
    for (uint32_t y = 0; y < img.height; y++)
        for (uint32_t x = 0; x < img.width; x++) {
            const uint16_t v = uint16_t(img.at(x, y) * 16u);
            std::memcpy(&deep.data[(size_t(y) * img.width + x) * 2], &v, 2);
        }
    ballcal::save_pgm("build/test/mono12.pgm", deep);
    Run r = run("sphere detect build/test/mono12.pgm --camera " + P + ".camera.yaml --json");
    assert_int_equal(r.code, 0);
    nlohmann::json j = nlohmann::json::parse(r.out);
    assert_int_equal(j["bits"], 12);
    assert_int_equal(j["spheres"].size(), 10);
    for (const auto &s : j["spheres"]) assert_true(s["flags"].empty());
    assert_true(j["rejected"].empty());
    // Told it is 16-bit data, the frame is dim but its noise is dimmer by as much (the limit is 6 sigma of
    // the measured noise): the same ten centres (to 0.005 px: the threshold differs, so the rays start
    // elsewhere; 0.0025 px measured), trusted, and the noise at 8-bit scale 16x smaller.
    const nlohmann::json j12 = j;
    r = run("sphere detect build/test/mono12.pgm --camera " + P + ".camera.yaml --bits 16 --json");
    j = nlohmann::json::parse(r.out);
    assert_int_equal(j["spheres"].size(), 10);
    assert_true(j["rejected"].empty());
    for (size_t k = 0; k < 10; k++)
        assert_true(std::hypot(j["spheres"][k]["u"].get<double>() - j12["spheres"][k]["u"].get<double>(),
                               j["spheres"][k]["v"].get<double>() - j12["spheres"][k]["v"].get<double>()) <
                    5e-3);
    assert_true(std::fabs(j["noise_dn"].get<double>() * 16 - j12["noise_dn"].get<double>()) < 0.1);
    // A contrast limit given at 8-bit scale applies to the declared depth: every sphere rejected, each says
    // why.
    r = run("sphere detect build/test/mono12.pgm --camera " + P +
            ".camera.yaml --bits 16 --min-contrast 20 --json");
    j = nlohmann::json::parse(r.out);
    assert_int_equal(j["rejected"].size(), 10);
    assert_true(
        j["rejected"][0]["reasons"][0].get<std::string>().find("low_contrast: median edge contrast") == 0);
    expect(run("sphere detect build/test/mono12.pgm --bits 16 --min-contrast 20"), 0,
           "build/test/mono12.pgm: no trusted sphere (10 candidates: 10 low_contrast)");
    expect(run("sphere detect build/test/mono12.pgm --bits 10"), 3, "build/test/mono12.pgm: pixel (");
    expect(run("sphere detect " + P + ".png --refine photometric"), 2, "needs --camera");
    expect(run("sphere detect " + P + ".png --radius-mm 10"), 2,
           "--radius-mm gives the 3D centre"); // issue 22
}

// docs/robustness.md, "Exit codes": 2 for every usage error (CLI11's own codes 100-114 are not
// passed on), 3 for bad input files, 4 when the result a command exists for is missing.
void test_exit_code_contract(void **)
{
    expect(run(""), 2, "A subcommand is required");
    expect(run("sphere detek x.pgm"), 2, "ballcal sphere: no command 'detek' (did you mean 'detect'?");
    expect(run("lienscan calibrate"), 2, "ballcal: no command 'lienscan' (did you mean 'linescan'?");
    expect(run("sphere detect " + P + ".png --correction exakt"), 2, "exakt");
    expect(run("sphere detect " + P + ".png --min-contrast nan"), 2, "'nan' is not a finite number");
    expect(run("sphere detect " + P + ".png --radius-mm -1"), 2, "-1 is outside [0, 10000]");
    expect(run("sphere detect " + P + ".png --overlay ''"), 2, "--overlay: an empty directory name");
    expect(run("board stream --seconds nan"), 2, "--seconds: 'nan' is not a finite number");
    expect(run("board stream --debounce-us -1"), 2, "-1 is outside [0, 10000000]");
    expect(run("board trigger -n -5"), 2, "-5 is outside [1, 1000000]");
    expect(run("board info --device usb:xyz:12"), 2, "'xyz' is not a 16-bit hex id");
    expect(run("board info --device tcp:1.2.3.4"), 2, "is not a device");
    // the default device is the capture board on USB, not a path relative to where the tool runs (issue 22)
    expect(run("board info"), 5, "usb:1d6b:0104: no such device with a ballcal bulk interface");
    expect(run("sphere rig-simulate -o build/test/never --unknown-positions"), 2,
           "--unknown-positions needs --cameras 2 or more");
    expect(run("sphere fit-correction build/test/five.csv --principal 1 -o build/test/out.json"), 2,
           "--principal");
    // a missing or unreadable input is bad input, named by the reader
    expect(run("sphere detect build/test/no_such.pgm"), 3,
           "build/test/no_such.pgm: cannot open (no such file)");
    expect(run("sphere detect /dev/null"), 3, "/dev/null: cannot open (not a regular file");
    expect(run("sphere bench build/test/no_such.pgm"), 3,
           "build/test/no_such.pgm: cannot open (no such file)");
    expect(run("--help"), 0, "Usage");
    // the sim firmware's own options: a negative or non-numeric rate is refused, not run
    const std::pair<const char *, const char *> bad[] = {
        {"--rate", "-1"}, {"--rate", "nan"}, {"--rate", "1e9"}, {"--frames", "-2"}, {"--frames", "1.5"}};
    for (const auto &[opt, val] : bad) {
        const std::string cmd = std::string("build/test/ballcal-fw ") + opt + " " + val + " 2>&1";
        FILE *p = popen(cmd.c_str(), "r");
        std::array<char, 512> buf{};
        const std::string out(buf.data(), fread(buf.data(), 1, buf.size() - 1, p));
        const int st = pclose(p);
        if (!WIFEXITED(st) || WEXITSTATUS(st) != 2 ||
            out.find(std::string(opt) + ": needs") == std::string::npos ||
            out.find(std::string(": ") + val + "\n") == std::string::npos)
            fail_msg("ballcal-fw %s %s: exit %d, '%s'", opt, val, WEXITSTATUS(st), out.c_str());
    }
    // the free-running sim camera's options: refused where they would be ignored or break the timing
    const std::pair<const char *, const char *> bad_timing[] = {
        {"--frames 3 --free-run 15", "are for service mode (--link), not --frames"},
        {"--link unix:build/test/fr.sock --flash build/test/fr.bin --frame-jitter-us 5", "needs --free-run"},
        {"--link unix:build/test/fr.sock --flash build/test/fr.bin --rate 100 --stage-jitter-us 6000",
         "must be under half the stage's trigger period"},
        {"--link unix:build/test/fr.sock --flash build/test/fr.bin --free-run 15 --frame-jitter-us 20000",
         "must be under a quarter of the frame period"}};
    for (const auto &[args, why] : bad_timing) {
        const std::string cmd = std::string("build/test/ballcal-fw ") + args + " 2>&1";
        FILE *p = popen(cmd.c_str(), "r");
        std::array<char, 512> buf{};
        const std::string out(buf.data(), fread(buf.data(), 1, buf.size() - 1, p));
        const int st = pclose(p);
        if (!WIFEXITED(st) || WEXITSTATUS(st) != 2 || out.find(why) == std::string::npos)
            fail_msg("ballcal-fw %s: exit %d, '%s'", args, WEXITSTATUS(st), out.c_str());
    }
    std::remove("build/test/fr.bin");
    // sphere score: a trusted detection that matches no true sphere fails the score (exit 4)
    const Run det = run("sphere detect " + P + ".png --camera " + P + ".camera.yaml --json");
    assert_int_equal(det.code, 0);
    nlohmann::json j = nlohmann::json::parse(det.out);
    nlohmann::json ghost = j["spheres"][0];
    ghost["u"] = ghost["u"].get<double>() + 50;
    j["spheres"].push_back(ghost);
    std::ofstream("build/test/eleven.jsonl") << j.dump() << "\n";
    expect(run("sphere score build/test/eleven.jsonl --truth " + P + ".truth.json"), 4, "1 unmatched");
    std::ofstream("build/test/ten.jsonl") << det.out;
    expect(run("sphere score build/test/ten.jsonl --truth " + P + ".truth.json"), 0, "0 unmatched");
}

// Issue 21's silent results: every one now an exit 3 naming the input, or a stderr line.
void test_meaning_checked(void **)
{
    // 100 spheres where a frame reports 64: the rest are named on stderr and in "rejected"
    // (two renders of 60 side by side: a scene holds 64)
    ballcal::Image both;
    for (int half = 0; half < 2; half++) {
        expect(run("sphere render -o build/test/many.pgm --random 60 --radius-mm 4 --z-min 1400 --z-max 1600 "
                   "--fx 1500 --seed " +
                   std::to_string(3 + half)),
               0, "60 spheres");
        const ballcal::Image h = ballcal::load_image("build/test/many.pgm");
        if (!half) {
            both = h;
            both.width = 2 * h.width;
            both.data.assign(size_t(both.width) * h.height, 0);
        }
        for (uint32_t y = 0; y < h.height; y++)
            std::memcpy(&both.data[size_t(y) * both.width + half * h.width], &h.data[size_t(y) * h.width],
                        h.width);
    }
    ballcal::save_pgm("build/test/many.pgm", both);
    Run r = run("sphere detect build/test/many.pgm");
    expect(r, 0, "more spheres were found than the 64 a frame reports");
    r = run("sphere detect build/test/many.pgm --json");
    assert_true(r.out.find("beyond the 64 spheres a frame reports") != std::string::npos);
    // a misspelt PARAMS.json key
    std::ofstream("build/test/typo.json")
        << R"({"format":"ballcal-params","version":1,"detect":{"treshold":40}})";
    expect(run("sphere detect " + P + ".png --params build/test/typo.json"), 3,
           "build/test/typo.json: unknown key 'detect.treshold' (did you mean 'detect.threshold'?)");
    // sphere ideal: the pose through the camera reader's checks, points behind the camera refused
    std::ofstream("build/test/pos.csv") << "x_mm,y_mm,z_mm\n0,0,0\n10,0,0\n0,0,-800\n";
    std::ofstream("build/test/pose_front.json") << R"({"rvec": [0, 0, 0], "tvec": [0, 0, 700]})";
    expect(run("sphere ideal build/test/pos.csv --camera " + P +
               ".camera.yaml --pose build/test/pose_front.json"),
           3, "build/test/pos.csv: line 4: the position is -100.000000 mm in front of the camera");
    std::ofstream("build/test/pos2.csv") << "x_mm,y_mm,z_mm\n0,0,0\n10,0,0\n";
    expect(run("sphere ideal build/test/pos2.csv --camera " + P +
               ".camera.yaml --pose build/test/pose_front.json"),
           0, "u_ideal,v_ideal");
    // sphere fit-correction with one wild row (u 1e6): left out by line, the rest fitted
    {
        std::ofstream c("build/test/pairs_wild.csv");
        c << "u_ideal,v_ideal,u_measured,v_measured\n";
        for (int j = 0; j < 5; j++)
            for (int i = 0; i < 6; i++) {
                const double u = 40 + 260.0 * i, v = 30 + 240.0 * j, du = u - 695.5, dv = v - 519.5;
                c << u - 2e-4 * du << "," << v - 2e-4 * dv << "," << (i == 2 && j == 3 ? 1e6 : u) << "," << v
                  << "\n";
            }
    }
    Run fr = run(
        "sphere fit-correction build/test/pairs_wild.csv --principal 695.5,519.5 -o build/test/wild.json");
    expect(fr, 0, "build/test/pairs_wild.csv: line 22: left out of the fit: measured and ideal are");
    expect(fr, 0, "29 pairs (1 left out)");
    // linescan calibrate on the POV-Ray frames of one stage depth only: refused, no model written
    {
        nlohmann::json fj = nlohmann::json::parse(std::ifstream("tests/data/povray/linescan_a/frames.json"));
        nlohmann::json keep = nlohmann::json::array();
        for (auto &f : fj["frames"]) {
            if (f["stage_mm"][2].get<double>() != 0) continue;
            f["image"] = "../../tests/data/povray/linescan_a/" + f["image"].get<std::string>();
            keep.push_back(f);
        }
        fj["frames"] = keep;
        fj["pattern"] = "../../tests/data/povray/linescan_a/" + fj["pattern"].get<std::string>();
        std::ofstream("build/test/ls_oneplane.json") << fj.dump();
        std::filesystem::remove("build/test/ls_oneplane_model.json");
        expect(run("linescan calibrate build/test/ls_oneplane.json -o build/test/ls_oneplane_model.json"), 3,
               "build/test/ls_oneplane.json: every crossing lies on one line of the view plane");
        assert_false(std::filesystem::exists("build/test/ls_oneplane_model.json"));
    }
    for (const auto &e : std::filesystem::directory_iterator("tests/fuzz/regress/camera")) {
        if (e.path().filename().string().rfind("timeout-", 0) != 0) continue;
        expect(run("sphere ideal build/test/pos2.csv --camera " + P + ".camera.yaml --pose " +
                   e.path().string()),
               3, e.path().string().c_str());
    }
}

} // namespace

// Issue 18: a directory of mixed formats (PNG, 8 and 16-bit TIFF, 12-bit PGM) measured with one job and
// with two gives the same bytes, in name order; TIFF gives the records PNG and PGM give; overlays are
// written per image; a live fake camera gives the file's records; the trace shows the points each
// centre was fitted on.
void test_batches_formats_overlays_live(void **)
{
    namespace fs = std::filesystem;
    const std::string dir = "build/test/batch";
    fs::remove_all(dir);
    fs::create_directories(dir + "/sub");
    const ballcal::Image img = ballcal::load_image(P + ".png");
    cv::Mat m8(int(img.height), int(img.width), CV_8U), m16(int(img.height), int(img.width), CV_16U);
    ballcal::Image deep = img;
    deep.bits = 16;
    deep.data.assign(size_t(img.width) * img.height * 2, 0);
    for (uint32_t y = 0; y < img.height; y++)
        for (uint32_t x = 0; x < img.width; x++) {
            const uint16_t v = uint16_t(img.at(x, y) * 16u); // 12-bit data in 16-bit storage
            std::memcpy(&deep.data[(size_t(y) * img.width + x) * 2], &v, 2);
            m8.at<uint8_t>(int(y), int(x)) = uint8_t(img.at(x, y));
            m16.at<uint16_t>(int(y), int(x)) = v;
        }
    fs::copy_file(P + ".png", dir + "/a.png");
    assert_true(cv::imwrite(dir + "/b.tif", m8));
    ballcal::save_pgm(dir + "/c.pgm", deep);
    assert_true(cv::imwrite(dir + "/d.tiff", m16));
    std::ofstream(dir + "/notes.txt") << "not an image\n";
    const std::string cam = " --camera " + P + ".camera.yaml";
    const Run one = run("sphere detect " + dir + cam + " --json --jobs 1");
    const Run two = run("sphere detect " + dir + cam + " --json --jobs 2");
    assert_int_equal(one.code, 0);
    assert_true(one.out == two.out);
    assert_true(one.out.find('\r') == std::string::npos); // no progress bar when stderr is not a terminal
    std::vector<nlohmann::json> rec;
    std::istringstream lines(one.out);
    for (std::string l; std::getline(lines, l);) rec.push_back(nlohmann::json::parse(l));
    assert_int_equal(rec.size(), 4);
    const char *names[] = {"/a.png", "/b.tif", "/c.pgm", "/d.tiff"};
    for (size_t i = 0; i < 4; i++) {
        assert_string_equal(rec[i]["image"].get<std::string>().c_str(), (dir + names[i]).c_str());
        rec[i].erase("image");
    }
    assert_true(rec[0] == rec[1]); // TIFF 8-bit: the PNG's record
    assert_true(rec[2] == rec[3]); // TIFF 16-bit: the PGM's
    assert_int_equal(rec[3]["bits"], 12);
    assert_int_equal(rec[0]["spheres"].size(), 10);
    // overlays, one per image; two inputs of one name are refused before anything is measured
    fs::copy_file(P + ".png", dir + "/sub/a.png");
    expect(run("sphere detect " + dir + " " + dir + "/sub" + cam + " --overlay build/test/ov"), 2,
           "would both write build/test/ov/a.overlay.png");
    fs::remove_all("build/test/ov");
    expect(run("sphere detect " + dir + cam + " --overlay build/test/ov -q"), 0, "10 spheres");
    for (const char *n : {"a", "b", "c", "d"}) {
        const cv::Mat o = cv::imread(std::string("build/test/ov/") + n + ".overlay.png");
        assert_int_equal(o.cols, int(img.width));
        assert_int_equal(o.channels(), 3);
    }
    expect(run("sphere detect " + dir + "/sub/none" + cam), 3, "none: cannot open (no such file)");
    // a bad file among good ones, two jobs: named in its place, the others measured, exit 3
    const Run mixed = run("sphere detect " + dir + "/a.png " + dir + "/sub/none.pgm " + dir + "/b.tif" + cam +
                          " --jobs 2 --json");
    assert_int_equal(mixed.code, 3);
    const size_t l1 = mixed.out.find("\"image\":\"" + dir + "/a.png\""),
                 l2 = mixed.out.find("none.pgm: cannot open (no such file)"),
                 l3 = mixed.out.find("\"image\":\"" + dir + "/b.tif\"");
    assert_true(l1 < l2 && l2 < l3 && l3 != std::string::npos);
    // float data is not measured: refused by name
    cv::Mat mf;
    m8.convertTo(mf, CV_32F);
    assert_true(cv::imwrite(dir + "/sub/float.tif", mf));
    expect(run("sphere detect " + dir + "/sub/float.tif"), 3,
           "float.tif: TIFF depth is not 8 or 16 bit unsigned");
    fs::create_directories(dir + "/empty");
    expect(run("sphere detect " + dir + "/empty"), 3, "the directory holds no image");
    expect(run("sphere detect"), 2, "give IMAGE files or directories, or --device aravis:ID");

    // the trace: every sphere's points used are as many as its edge_points, and refit give its ellipse
    ballcal::DetectSettings ds;
    ds.camera = P + ".camera.yaml";
    ballcal::Detector det(ballcal::make_detect_config(ds));
    det.set_trace(true);
    const ballcal::FrameReport fr = det.measure(img, "a");
    assert_int_equal(fr.outlines.size(), fr.fo.spheres.size());
    for (size_t i = 0; i < fr.fo.spheres.size(); i++) {
        assert_int_equal(fr.outlines[i].used.size(), fr.fo.spheres[i].edge_points);
        for (const auto &p : fr.outlines[i].used) {
            const double dx = p[0] - fr.fo.spheres[i].ecx, dy = p[1] - fr.fo.spheres[i].ecy;
            assert_true(std::hypot(dx, dy) < fr.fo.spheres[i].ea + 1.0); // on the outline, not elsewhere
        }
    }
    // and the same record as without it
    ballcal::Detector plain(ballcal::make_detect_config(ds));
    assert_true(plain.measure(img, "a").record == fr.record);

    // live: Aravis's fake camera showing the frame gives the file's record, frame after frame
    const Run live =
        run("sphere detect --device aravis:Fake_1 --inject " + P + ".png" + cam + " --frames 4 --json");
    assert_int_equal(live.code, 0);
    std::istringstream ll(live.out);
    int frames = 0;
    nlohmann::json summary;
    const nlohmann::json want = rec[0];
    for (std::string l; std::getline(ll, l);) {
        nlohmann::json j = nlohmann::json::parse(l);
        if (j.contains("measured")) {
            summary = j;
            continue;
        }
        assert_string_equal(j["injected"].get<std::string>().c_str(), (P + ".png").c_str());
        assert_true(j["image"].get<std::string>().rfind("aravis:Fake_1#", 0) == 0);
        for (const char *k : {"image", "frame_id", "timestamp_ns", "injected"}) j.erase(k);
        assert_true(j == want);
        frames++;
    }
    assert_int_equal(frames, 4);
    assert_int_equal(summary["measured"], 4);
    assert_int_equal(summary["dropped"], 0);
    // a camera faster than the measurement: what the full queue loses is counted, not hidden
    const Run fast = run("sphere detect --device aravis:Fake_1 --inject " + P + ".png" + cam +
                         " --frames 10 --frame-rate 1000 --queue 2 --json");
    assert_int_equal(fast.code, 0);
    const nlohmann::json sumj = nlohmann::json::parse(fast.out.substr(fast.out.rfind("{\"device\"")));
    assert_int_equal(sumj["measured"], 10);
    assert_true(sumj["dropped"].get<int>() >= 1);
    assert_true(sumj["dropped"] == std::max(sumj["underruns"].get<int>(), sumj["frame_id_gaps"].get<int>()));
    // Mono16 holding 12-bit data is measured at 12 bits, as the 16-bit file is
    const Run mono16 = run("sphere detect --device aravis:Fake_1 --inject " + dir + "/c.pgm" + cam +
                           " --pixel-format Mono16 --frames 1 --json");
    nlohmann::json r16 = nlohmann::json::parse(mono16.out.substr(0, mono16.out.find('\n')));
    for (const char *k : {"image", "frame_id", "timestamp_ns", "injected"}) r16.erase(k);
    assert_true(r16 == rec[2]);
    expect(run("sphere detect --device aravis:Nope_9 --frames 1"), 5, "cameras seen:");
    expect(run("sphere detect --device usb --frames 1"), 2, "expected aravis:ID");
    expect(run("sphere cameras --fake"), 0, "aravis:Fake_1");
}

int main()
{
    const CMUnitTest tests[] = {
        cmocka_unit_test(test_bad_inputs_exit_3_naming_the_input),
        cmocka_unit_test(test_json_output_and_help),
        cmocka_unit_test(test_bit_depth_and_reasons),
        cmocka_unit_test(test_exit_code_contract),
        cmocka_unit_test(test_meaning_checked),
        cmocka_unit_test(test_batches_formats_overlays_live),
    };
    return cmocka_run_group_tests_name("cli", tests, nullptr, nullptr);
}
