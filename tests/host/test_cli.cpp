// The command line as a user meets it: exit codes scripts can test, and
// messages that name the input and the problem (docs/robustness.md).
#include <array>
#include <cstdio>
#include <fstream>
#include <string>
#include <sys/wait.h>

#include <nlohmann/json.hpp>

#include "host_test_util.h"

namespace
{

struct Run {
    int code;
    std::string out;
};

Run run(const std::string &args)
{
    const std::string cmd = "build/bin/ballcal " + args + " 2>&1";
    FILE *p = popen(cmd.c_str(), "r");
    Run r{-1, ""};
    if (!p) return r;
    std::array<char, 4096> buf;
    size_t n;
    while ((n = fread(buf.data(), 1, buf.size(), p)) > 0) r.out.append(buf.data(), n);
    const int st = pclose(p);
    r.code = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
    return r;
}

void expect(const Run &r, int code, const char *needle)
{
    if (r.code != code || r.out.find(needle) == std::string::npos) {
        print_error("exit %d (expected %d), output:\n%s\n(expected to contain '%s')\n", r.code, code,
                    r.out.c_str(), needle);
        fail();
    }
}

const std::string P = "tests/data/povray/spheres_a";

void test_bad_inputs_exit_3_naming_the_input(void **)
{
    std::ofstream("build/test/not_an_image.txt") << "hello\n";
    expect(run("sphere detect build/test/not_an_image.txt"), 3,
           "build/test/not_an_image.txt: unknown image format");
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
    for (const char *c : {"detect", "simulate", "fit-correction", "ideal", "sensitivity", "workflow-demo",
                          "render", "score", "bench", "accuracy"})
        expect(run(std::string("sphere ") + c + " --help"), 0, "Usage");
}

} // namespace

int main()
{
    const CMUnitTest tests[] = {
        cmocka_unit_test(test_bad_inputs_exit_3_naming_the_input),
        cmocka_unit_test(test_json_output_and_help),
    };
    return cmocka_run_group_tests_name("cli", tests, nullptr, nullptr);
}
