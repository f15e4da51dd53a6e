// Host tests: fixed-point core against the double reference (differential),
// the POV-Ray sample against its ground truth, and the input readers.
#include <cmath>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>
#include <stdexcept>

#include "host_test_util.h"

#include <opencv2/core.hpp>

#include "common/camera.h"
#include "sphere/engine.h"
#include "common/image_io.h"
#include "sim/scene.h"

using namespace ballcal;

namespace
{

void differential(const bcr_scene &s, const char *what)
{
    auto ws = std::make_unique<bc_workspace>();
    Image img = render_image(s);
    for (const char *corr : {"exact", "none", "poly"}) {
        Params dp = params_for(s.cam, "exact");
        dp.correction = corr;
        // Gu 2012's Table 2 coefficients (a), half of them for v (b).
        Poly pl;
        pl.u0 = s.cam.cx;
        pl.v0 = s.cam.cy;
        pl.a = {-0.0000180, -0.000069, -0.0000226, 0.0203, 0.0083, 1.1022};
        for (size_t i = 0; i < 6; i++) pl.b[i] = 0.5 * pl.a[i];
        dp.poly = pl;
        const bc_params bp = to_fixed(dp);
        const Params view = from_fixed(bp);
        FrameOut a = detect_fixed(img, bp, *ws), b = detect_float(img, bp, view, *ws);
        assert_int_equal(a.spheres.size(), b.spheres.size());
        double worst = 0;
        for (size_t i = 0; i < a.spheres.size(); i++) {
            if (a.spheres[i].flags & BC_FLAG_NO_CENTER) continue;
            worst =
                std::max(worst, std::hypot(a.spheres[i].u - b.spheres[i].u, a.spheres[i].v - b.spheres[i].v));
            assert_int_equal(a.spheres[i].flags & ~uint32_t(BC_FLAG_POOR_FIT),
                             b.spheres[i].flags & ~uint32_t(BC_FLAG_POOR_FIT));
            // the centre's 1 sigma (bc_center_cov): the same to 3 % on either axis (the core's squared
            // residuals are Q16 px^2, truncated: a clean 6-9 px outline's RMS of 0.02 px reads 1-2.5 % low)
            assert_true(a.spheres[i].has_cov == b.spheres[i].has_cov);
            for (size_t k : {size_t(0), size_t(2)})
                if (a.spheres[i].has_cov)
                    assert_true(std::fabs(std::sqrt(a.spheres[i].center_cov[k]) -
                                          std::sqrt(b.spheres[i].center_cov[k])) <=
                                0.03 * std::sqrt(b.spheres[i].center_cov[k]) + 2e-5);
        }
        print_message("%s (%s): fixed vs float worst %.5f px over %zu spheres\n", what, corr, worst,
                      a.spheres.size());
        assert_true(worst <= 0.002);
    }
}

void test_differential_8bit(void **)
{
    bcr_camera cam{1392, 1040, 1500, 1500, 695.5, 519.5, {0, 0, 0, 0, 0}};
    differential(random_scene(cam, 12, 15, 700, 1000, 11), "8-bit f=1500");
    differential(random_scene(cam, 14, 4, 700, 1000, 14), "8-bit f=1500 r 6-9 px");
    cam.fx = cam.fy = 900;
    cam.dist[0] = -0.2;
    cam.dist[1] = 0.05;
    differential(random_scene(cam, 10, 15, 500, 800, 12), "8-bit f=900 k1=-0.2");
}

void test_differential_16bit(void **)
{
    bcr_camera cam{1392, 1040, 3600, 3600, 695.5, 519.5, {0, 0, 0, 0, 0}};
    bcr_scene s = random_scene(cam, 12, 20, 1500, 2500, 13);
    s.bits = 16;
    s.bg *= 256;
    s.fg *= 256;
    s.noise *= 256;
    differential(s, "16-bit f=3600");
}

void test_differential_stems(void **)
{
    // Spheres held by stems a quarter to a third of their diameter wide (the disc path of
    // bc_measure_sphere): both engines take the same path, flags and centres.
    bcr_camera cam{1392, 1040, 1500, 1500, 695.5, 519.5, {0, 0, 0, 0, 0}};
    for (int dark = 0; dark <= 1; dark++) {
        bcr_scene s = random_scene(cam, 8, 15, 700, 1000, 21 + uint64_t(dark));
        if (dark) std::swap(s.bg, s.fg);
        s.nocc = 0;
        for (int i = 0; i < 4 && i < s.nspheres; i++) {
            double u, v, uu, vu;
            bcr_truth(&s, i, &u, &v, &uu, &vu);
            const double r = cam.fx * s.s[i].r / s.s[i].c[2], w = r * (i % 2 ? 0.33 : 0.25);
            s.occ[s.nocc++] = {u - w, v, u + w, v + 300, s.fg};
        }
        differential(s, dark ? "dark spheres on stems" : "bright spheres on stems");
    }
}

void test_povray_sample(void **)
{
    // The independent ray tracer's frame: exact mode against its truth.
    const std::string dir = "tests/data/povray/";
    Image img = load_image(dir + "spheres_a.png");
    Params dp;
    dp.camera = load_camera_yaml(dir + "spheres_a.camera.yaml");
    dp.correction = "exact";
    const bc_params bp = to_fixed(dp);
    auto ws = std::make_unique<bc_workspace>();
    std::ifstream tf(dir + "spheres_a.truth.json");
    const nlohmann::json truth = nlohmann::json::parse(tf);
    for (int engine = 0; engine < 2; engine++) {
        FrameOut fo = engine ? detect_float(img, bp, from_fixed(bp), *ws) : detect_fixed(img, bp, *ws);
        double s2 = 0, worst = 0, s2_ell = 0;
        size_t n = 0;
        for (const auto &s : fo.spheres) {
            assert_int_equal(s.flags, 0);
            double best = 1e9, ell = 0;
            for (const auto &t : truth["spheres"]) {
                const double d =
                    std::hypot(t["proj"][0].get<double>() - s.u, t["proj"][1].get<double>() - s.v);
                if (d < best) {
                    best = d;
                    ell = std::hypot(t["proj"][0].get<double>() - s.ecx, t["proj"][1].get<double>() - s.ecy);
                }
            }
            s2 += best * best;
            s2_ell += ell * ell;
            worst = std::max(worst, best);
            n++;
        }
        const double rms = std::sqrt(s2 / double(n));
        print_message(
            "POV-Ray spheres_a (%s): exact rms %.4f px, worst %.4f px, ellipse-centre rms %.4f px, n=%zu\n",
            engine ? "float" : "fixed", rms, worst, std::sqrt(s2_ell / double(n)), n);
        assert_int_equal(n, truth["spheres"].size());
        assert_true(rms <= 0.010);
    }
}

void test_pgm_reader(void **)
{
    const std::string hdr = "P5\n# comment\n16 8\n255\n";
    std::string ok = hdr + std::string(128, '\x40');
    Image img = parse_pgm(reinterpret_cast<const uint8_t *>(ok.data()), ok.size(), "ok.pgm");
    assert_int_equal(img.width, 16);
    assert_int_equal(img.bits, 8);
    std::string deep = "P5 8 8 4095 " + std::string(128, '\x01');
    img = parse_pgm(reinterpret_cast<const uint8_t *>(deep.data()), deep.size(), "deep.pgm");
    assert_int_equal(img.bits, 12);
    assert_int_equal(img.at(0, 0), 0x0101);
    auto parse = [](const std::string &s) {
        parse_pgm(reinterpret_cast<const uint8_t *>(s.data()), s.size(), "bad.pgm");
    };
    expect_error([&] { parse("P6\n16 8\n255\n"); }, "unsupported PNM type P6");
    expect_error([&] { parse(hdr + std::string(127, '\0')); }, "truncated");
    expect_error([&] { parse("P5\n99999999 8\n255\n"); }, "width exceeds");
    expect_error([&] { parse("P5\n16"); }, "header ends");
    expect_error([&] { parse("P5\n4 4\n255\n" + std::string(16, 'a')); }, "smaller than 8x8");
    expect_error([&] { parse("GIF89a"); }, "not a PGM");
    // a sample above maxval is refused by pixel (issue 36: it was measured at 8 bits, or clamped to maxval)
    std::string over = "P5 8 8 100 " + std::string(64, '\x40');
    over[11 + 8 * 3 + 5] = char(101);
    expect_error([&] { parse(over); }, "bad.pgm: pixel (5, 3) is 101, above the PGM's maxval 100");
    std::string over16 = "P5 8 8 1023 " + std::string(128, '\x01');
    over16[12 + 2 * 9] = '\x04'; // pixel (1, 1): 0x0401 = 1025
    expect_error([&] { parse(over16); }, "pixel (1, 1) is 1025, above the PGM's maxval 1023");
    const std::string at = "P5 8 8 100 " + std::string(64, char(100)); // at maxval: read
    img = parse_pgm(reinterpret_cast<const uint8_t *>(at.data()), at.size(), "at.pgm");
    assert_int_equal(img.at(7, 7), 100);
}

void test_params_reader(void **)
{
    const std::string good = R"({"format":"ballcal-params","version":1,"correction":"poly",
        "poly":{"principal":[695.5,519.5],"a":[-1.8e-5,-6.9e-5,-2.26e-5,0.0203,0.0083,1.1022],
                "b":[-1e-5,-2e-5,-3e-5,0.01,0.02,0.5]}})";
    Params p = parse_params_json(good, "good.json");
    const bc_params b = to_fixed(p);
    const Params back = from_fixed(b);
    for (size_t i = 0; i < 6; i++)
        assert_near(back.poly->a[i], p.poly->a[i], 1e-9 + std::fabs(p.poly->a[i]) * 1e-5);
    expect_error([] { parse_params_json("{\"format\":\"ballcal-params\",\"version\":2}", "v2.json"); },
                 "unknown params version 2");
    // a misspelt key is refused with the nearest known one, at any level (issue 21)
    expect_error(
        [] { parse_params_json(R"({"format":"ballcal-params","version":1,"corection":"poly"})", "m.json"); },
        "m.json: unknown key 'corection' (did you mean 'correction'?)");
    expect_error(
        [] {
            parse_params_json(R"({"format":"ballcal-params","version":1,"detect":{"treshold":40}})",
                              "m.json");
        },
        "m.json: unknown key 'detect.treshold' (did you mean 'detect.threshold'?)");
    expect_error(
        [] {
            parse_params_json(
                R"({"format":"ballcal-params","version":1,"camera":{"fx":1,"fy":1,"cx":1,"cy":1,"k1":0}})",
                "m.json");
        },
        "unknown key 'camera.k1'");
    expect_error(
        [] {
            parse_params_json("{\"format\":\"ballcal-params\",\"version\":1,\"sphere_radius_mm\":NaN}",
                              "nan.json");
        },
        "not valid JSON");
    expect_error(
        [] {
            parse_params_json(R"({"format":"ballcal-params","version":1,"poly":{"principal":[0,0],
                "a":[1e30,0,0,0,0,0],"b":[0,0,0,0,0,0]}})",
                              "big.json");
        },
        "outside the fixed-point range");
    expect_error(
        [] {
            parse_params_json(R"({"format":"ballcal-params","version":1,"correction":"exact"})", "c.json");
        },
        "no camera");
    expect_error([] { parse_params_json("[1,2]", "arr.json"); }, "must be an object");
}

void test_camera_reader(void **)
{
    const char *path = "build/test/cam_skew.yaml";
    {
        std::ofstream f(path);
        f << "%YAML:1.0\n---\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n"
             "   data: [ 1500., 2., 640., 0., 1500., 512., 0., 0., 1. ]\n";
    }
    expect_error([&] { load_camera_yaml(path); }, "skew");
    expect_error([&] { load_camera_yaml("build/test/does-not-exist.yaml"); }, "cannot open");
    Camera c = load_camera_yaml("tests/data/povray/spheres_a.camera.yaml");
    assert_int_equal(c.width, 1280);
    assert_near(c.fx, 1500, 0);
    // meaning, not only syntax (issue 21): the last row is 0 0 1, the types are floating point, and a
    // key appears once
    auto yaml = [](const std::string &dt, const std::string &data, const std::string &extra = "") {
        return "%YAML:1.0\n---\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: " + dt +
               "\n   data: [ " + data + " ]\n" + extra;
    };
    const std::string K = "1500., 0., 640., 0., 1500., 512., ";
    expect_error([&] { parse_camera_yaml(yaml("d", K + "0., 0., 2."), "k22.yaml"); },
                 "k22.yaml: camera_matrix[2][2] is 2.000000, must be 1");
    expect_error([&] { parse_camera_yaml(yaml("d", K + "0., 0., 0."), "k22.yaml"); },
                 "camera_matrix[2][2] is 0");
    expect_error([&] { parse_camera_yaml(yaml("d", K + "0.5, 0., 1."), "k20.yaml"); },
                 "k20.yaml: camera_matrix[2][0] is 0.500000, must be 0");
    expect_error(
        [&] { parse_camera_yaml(yaml("d", "1500., 0., 640., 3., 1500., 512., 0., 0., 1."), "k10.yaml"); },
        "camera_matrix[1][0] is 3");
    expect_error([&] { parse_camera_yaml(yaml("u", K + "0., 0., 1."), "u.yaml"); },
                 "u.yaml: camera_matrix: dt must be d or f");
    expect_error(
        [&] {
            parse_camera_yaml(yaml("d", K + "0., 0., 1.", yaml("d", K + "0., 0., 1.").substr(14)),
                              "dup.yaml");
        },
        "dup.yaml: line 8: camera_matrix appears twice (first on line 3)");
    c = parse_camera_yaml(yaml("f", K + "0., 0., 1."), "f.yaml");
    assert_near(c.cx, 640, 0);
    // issue 36: a size of 0 (it switched the size check off), one size without the other, a flow-style
    // matrix, a byte order mark
    const std::string k = yaml("d", K + "0., 0., 1.").substr(14);
    expect_error(
        [&] { parse_camera_yaml("%YAML:1.0\n---\nimage_width: 0\nimage_height: 480\n" + k, "w0.yaml"); },
        "w0.yaml: image_width is 0: a camera's size is 1..65535 px");
    expect_error([&] { parse_camera_yaml("%YAML:1.0\n---\nimage_height: 70000\n" + k, "h.yaml"); },
                 "h.yaml: image_height is 70000");
    expect_error([&] { parse_camera_yaml("%YAML:1.0\n---\nimage_height: 480\n" + k, "h.yaml"); },
                 "h.yaml: image_height without image_width");
    expect_error([&] { parse_camera_yaml(R"({"image_width": 0, "image_height": 0})", "w0.json"); },
                 "w0.json: image_width is 0");
    expect_error(
        [&] {
            parse_camera_yaml(
                "%YAML:1.0\n---\ncamera_matrix: !!opencv-matrix {rows: 3, cols: 3, dt: d, data: "
                "[1500, 0, 640, 0, 1500, 512, 0, 0, 1]}\n",
                "tagflow.yaml");
        },
        "tagflow.yaml: line 3: a flow-style mapping ('{ ... }') is not read");
    expect_error([&] { parse_camera_yaml("%YAML:1.0\n---\ncamera_matrix:\n  {rows: 3}\n", "f2.yaml"); },
                 "f2.yaml: line 4: a flow-style mapping");
    expect_error([&] { parse_camera_yaml("%YAML:1.0\n---\ncamera_matrix: !!binary AAAA\n", "tag.yaml"); },
                 "tag.yaml: line 3: unsupported tag: only !!opencv-matrix is read");
    c = parse_camera_yaml("\xEF\xBB\xBF" + yaml("d", K + "0., 0., 1."), "bom.yaml");
    assert_near(c.fx, 1500, 0);
    // FileStorage XML, malformed: refused by line, before anything is read
    const std::string xk = "<camera_matrix type_id=\"opencv-matrix\"><rows>3</rows><cols>3</cols><dt>d</dt>"
                           "<data>1500. 0. 640. 0. 1500. 512. 0. 0. 1.</data></camera_matrix>\n";
    auto xml = [&](const std::string &body) {
        return "<?xml version=\"1.0\"?>\n<opencv_storage>\n" + body + "</opencv_storage>\n";
    };
    c = parse_camera_yaml(xml("<image_width>1280</image_width><image_height>1024</image_height>\n" + xk),
                          "ok.xml");
    assert_near(c.cy, 512, 0);
    assert_int_equal(c.height, 1024);
    const std::string cut = xml(xk).substr(0, xml(xk).find("</data>"));
    expect_error([&] { parse_camera_yaml(cut, "cut.xml"); }, "cut.xml: line 3: <data> is not closed");
    expect_error([&] { parse_camera_yaml(xml("<a><b></a></b>\n" + xk), "nest.xml"); },
                 "nest.xml: line 3: </a> closes <b>");
    expect_error(
        [&] { parse_camera_yaml("<?xml version=\"1.0\"?>\n<!DOCTYPE x>\n<opencv_storage/>", "dt.xml"); },
        "dt.xml: line 2: DOCTYPE, CDATA and processing instructions are not read");
    expect_error([&] { parse_camera_yaml(xml("<n>&xxe;</n>\n" + xk), "ent.xml"); },
                 "ent.xml: line 3: an entity other than");
    expect_error([&] { parse_camera_yaml(xml(xk + xk), "dup.xml"); },
                 "dup.xml: line 4: camera_matrix appears twice (first on line 3)");
    std::string xu = xk;
    xu.replace(xu.find("<dt>d"), 5, "<dt>u");
    expect_error([&] { parse_camera_yaml(xml(xu), "u.xml"); }, "u.xml: camera_matrix: dt must be d or f");
    std::string xbig = xk;
    xbig.replace(xbig.find("<rows>3"), 7, "<rows>100000");
    expect_error([&] { parse_camera_yaml(xml(xbig), "big.xml"); },
                 "big.xml: camera_matrix is 100000x3, at most 9");
    std::string xshort = xk;
    xshort.replace(xshort.find(" 1.</data>"), 3, "");
    expect_error([&] { parse_camera_yaml(xml(xshort), "short.xml"); },
                 "short.xml: camera_matrix: data has 8 values, rows x cols is 9");
    expect_error([&] { parse_camera_yaml(xml("<image_width>wide</image_width>\n" + xk), "w.xml"); },
                 "w.xml: image_width must be an integer");
    expect_error([&] { parse_camera_yaml("<?xml version=\"1.0\"?>\n<storage/>", "root.xml"); },
                 "root.xml: line 2: the root element is <storage>, not <opencv_storage>");
    std::string deep;
    for (int i = 0; i < 40; i++) deep += "<a>";
    expect_error([&] { parse_camera_yaml(xml(deep), "deep.xml"); },
                 "deep.xml: line 3: elements nested more than 16 deep");
}

// Camera files as OpenCV writes and reads them (issue 22): what cv::FileStorage writes for a camera with
// the keys OpenCV's calibration sample adds (calibration_time, a comment, strings plain and quoted, a
// nested map, a sequence of integers) in YAML and in JSON; and a hand-written file with plain text. Each is
// read to the same camera; only what is wrong for a camera is refused.
void test_camera_files_opencv_writes(void **)
{
    const cv::Mat K = (cv::Mat_<double>(3, 3) << 1234.5, 0, 639.25, 0, 1230.75, 511.5, 0, 0, 1);
    const cv::Mat D = (cv::Mat_<double>(1, 5) << -0.21, 0.05, 1e-4, -2e-4, 0.01);
    for (const char *ext : {"yml", "json", "xml"}) {
        const std::string path = std::string("build/test/opencv_written.") + ext;
        {
            cv::FileStorage fs(path, cv::FileStorage::WRITE);
            fs << "calibration_time"
               << "Mon 21 Dec 2026 00:30:00 UTC";
            fs.writeComment("flags: +fix_principal_point");
            fs << "nr_of_frames" << 25 << "image_width" << 1392 << "image_height" << 1040;
            fs << "camera_name"
               << "cam0"
               << "lens"
               << "Fujinon HF16XA-5M, f 16 mm";
            fs << "square_size" << 50.0 << "flags" << 14;
            fs << "sensor"
               << "{"
               << "vendor"
               << "Sony"
               << "model"
               << "IMX304"
               << "pixel_um" << 3.45 << "}";
            fs << "used_views" << std::vector<int>{0, 1, 2, 5};
            fs << "camera_matrix" << K << "distortion_coefficients" << D;
            fs << "avg_reprojection_error" << 0.0312;
        }
        const Camera c = load_camera_yaml(path);
        assert_int_equal(c.width, 1392);
        assert_int_equal(c.height, 1040);
        assert_near(c.fx, 1234.5, 0);
        assert_near(c.fy, 1230.75, 0);
        assert_near(c.cx, 639.25, 0);
        assert_near(c.dist[0], -0.21, 0);
        assert_near(c.dist[4], 0.01, 0);
        // and what OpenCV reads back from it is what we read
        cv::FileStorage back(path, cv::FileStorage::READ);
        cv::Mat K2;
        back["camera_matrix"] >> K2;
        assert_near(K2.at<double>(1, 1), c.fy, 0);
    }
    // hand-written: plain text values (OpenCV reads them as strings)
    const std::string hand = "%YAML:1.0\n---\ncalibration_time: \"Mon Dec 21 10:00:00 2026\"\n"
                             "camera_name: left camera (bench 2)\nnotes: 'lens refocused, f/4'\n"
                             "image_width: 1392\nimage_height: 1040\n"
                             "camera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n"
                             "   data: [ 1500., 0., 695.5, 0., 1500., 519.5, 0., 0., 1. ]\n"
                             "distortion_coefficients: [ -0.05, 0., 0., 0., 0. ]\n";
    Camera c = parse_camera_yaml(hand, "hand.yaml");
    assert_near(c.cx, 695.5, 0);
    assert_near(c.dist[0], -0.05, 0);
    // what OpenCV itself cannot read unquoted (its parser fails with "parseValue") is refused with the fix
    expect_error([&] { parse_camera_yaml("%YAML:1.0\n---\nt: Mon 10:00:00\n" + hand.substr(15), "t.yaml"); },
                 "t.yaml: line 3: unsupported value: quote text that holds ':'");
    // JSON: only what is wrong for a camera is refused, by name
    const std::string jk = R"("camera_matrix": {"type_id": "opencv-matrix", "rows": 3, "cols": 3, "dt": "d",
        "data": [1500, 0, 695.5, 0, 1500, 519.5, 0, 0, 1]})";
    c = parse_camera_yaml("{" + jk + R"(, "image_width": 1392, "image_height": 1040, "note": "any"})",
                          "k.json");
    assert_near(c.fy, 1500, 0);
    expect_error(
        [&] {
            parse_camera_yaml(R"({"camera_matrix": {"type_id": "opencv-matrix", "rows": 3, "cols": 3,
        "dt": "u", "data": [1500, 0, 695.5, 0, 1500, 519.5, 0, 0, 1]}})",
                              "u.json");
        },
        "u.json: camera_matrix: dt must be d or f");
    expect_error(
        [&] {
            parse_camera_yaml(R"({"camera_matrix": {"type_id": "opencv-matrix", "rows": 3, "cols": 3,
        "dt": "d", "data": [1500, 0, 695.5, 0, 1500, 519.5, 0, 0, 2]}})",
                              "k22.json");
        },
        "k22.json: camera_matrix[2][2] is 2.000000, must be 1");
    expect_error(
        [&] {
            parse_camera_yaml(R"({"camera_matrix": {"type_id": "opencv-matrix", "rows": 3, "cols": 3,
        "dt": "d", "data": [1500, 0, 695.5]}})",
                              "short.json");
        },
        "short.json: camera_matrix: data has 3 values, rows x cols is 9");
    expect_error([&] { parse_camera_yaml("{" + jk + R"(, "image_width": 13.5})", "w.json"); },
                 "w.json: image_width must be an integer");
    // a pose that FileStorage wrote as JSON
    {
        cv::FileStorage fs("build/test/pose_fs.json", cv::FileStorage::WRITE);
        fs << "rvec" << (cv::Mat_<double>(3, 1) << 0.1, -0.2, 0.3) << "tvec"
           << (cv::Mat_<double>(3, 1) << 1, 2, 700);
    }
    const Pose p = load_pose_file("build/test/pose_fs.json");
    assert_near(p.rvec[1], -0.2, 0);
    assert_near(p.tvec[2], 700, 0);
}

// The pose reader of `sphere ideal --pose` (issue 21: it skipped the camera reader's checks and hung
// on the fuzzer's timeout files).
void test_pose_reader(void **)
{
    for (const auto &e : std::filesystem::directory_iterator("tests/fuzz/regress/camera"))
        expect_error([&] { load_pose_file(e.path().string()); }, e.path().string().c_str());
    std::ofstream("build/test/pose.yaml")
        << "%YAML:1.0\n---\nrvec: !!opencv-matrix\n   rows: 3\n   cols: 1\n"
           "   dt: d\n   data: [ 0.1, -0.2, 0.3 ]\ntvec: [ 1., 2., 700. ]\n";
    Pose p = load_pose_file("build/test/pose.yaml");
    assert_near(p.rvec[1], -0.2, 0);
    assert_near(p.tvec[2], 700, 0);
    std::ofstream("build/test/pose.json") << R"({"rvec": [0.1, -0.2, 0.3], "tvec": [1, 2, 700]})";
    p = load_pose_file("build/test/pose.json");
    assert_near(p.tvec[0], 1, 0);
    std::ofstream("build/test/pose_bad.json") << R"({"rvec": [0.1, -0.2, 0.3], "tvek": [1, 2, 700]})";
    expect_error([] { load_pose_file("build/test/pose_bad.json"); },
                 "build/test/pose_bad.json: unknown key 'tvek' (did you mean 'tvec'?)");
    std::ofstream("build/test/pose_nan.yaml")
        << "%YAML:1.0\n---\nrvec: [ .nan, 0., 0. ]\ntvec: [ 1., 2., 700. ]\n";
    expect_error([] { load_pose_file("build/test/pose_nan.yaml"); }, "build/test/pose_nan.yaml");
    std::ofstream("build/test/pose_spin.json") << R"({"rvec": [100, 0, 0], "tvec": [1, 2, 700]})";
    expect_error([] { load_pose_file("build/test/pose_spin.json"); }, "not a Rodrigues vector");
    std::ofstream("build/test/calib1.json")
        << R"({"cameras": [{"name": "a", "rvec_stage_to_camera": [0.1, 0, 0], "tvec_stage_to_camera_mm": [0, 0, 500]}]})";
    p = load_pose_file("build/test/calib1.json"); // calibrate-camera's output, read directly
    assert_near(p.rvec[0], 0.1, 0);
    assert_near(p.tvec[2], 500, 0);
    std::ofstream("build/test/calib2.json") << R"({"cameras": [{"name": "a"}, {"name": "b"}]})";
    expect_error([] { load_pose_file("build/test/calib2.json"); }, "holds 2 cameras");
}

} // namespace

int main()
{
    const CMUnitTest tests[] = {
        cmocka_unit_test(test_differential_8bit),
        cmocka_unit_test(test_differential_16bit),
        cmocka_unit_test(test_differential_stems),
        cmocka_unit_test(test_povray_sample),
        cmocka_unit_test(test_pgm_reader),
        cmocka_unit_test(test_params_reader),
        cmocka_unit_test(test_camera_reader),
        cmocka_unit_test(test_pose_reader),
        cmocka_unit_test(test_camera_files_opencv_writes),
    };
    return cmocka_run_group_tests_name("host", tests, nullptr, nullptr);
}
