// What one command writes, the next reads, and no silent wrong answer in between (issue 36): the strict
// JSON reader every format goes through, the params file's correction obeyed, the board's RESULT checked.
#include <array>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <sys/wait.h>

#include <nlohmann/json.hpp>

#include "host_test_util.h"
#include "ballcal/bc_record.h"
#include "board/link.h"
#include "common/camera.h"
#include "common/exit_codes.h"
#include "common/input.h"

namespace
{

const std::string D = "build/test/contract";
const std::string P = "tests/data/povray/spheres_a";

std::string put(const std::string &name, const std::string &text)
{
    std::filesystem::create_directories(D);
    const std::string p = D + "/" + name;
    std::ofstream(p, std::ios::binary) << text;
    return p;
}

void test_duplicate_keys_refused_by_path(void **)
{
    using ballcal::parse_json_input;
    expect_error([] { parse_json_input(R"({"a": 1, "a": 2})", "X.json"); }, "X.json: key 'a' appears twice");
    expect_error([] { parse_json_input(R"({"camera": {"fx": 1, "fy": 2, "fx": 3}})", "X.json"); },
                 "key 'camera.fx' appears twice");
    expect_error([] { parse_json_input(R"({"frames": [{"tvec": [0], "tvec": [1]}]})", "X.json"); },
                 "key 'frames[0].tvec' appears twice");
    expect_error([] { parse_json_input(R"({"f": [1, [2], {"a": 1}, {"b": {"c": 1, "c": 2}}]})", "X"); },
                 "key 'f[3].b.c' appears twice");
    // the same key in two objects is not a duplicate
    const nlohmann::json ok = parse_json_input(R"({"p": [{"x": 1}, {"x": 2}], "q": {"x": 3}, "x": 4})", "X");
    assert_int_equal(ok["x"].get<int>(), 4);
    // the library's own words never reach the user; the encoding is named
    expect_error([] { parse_json_input("{\"a\": 1,}", "X.json"); }, "X.json: not valid JSON at line 1");
    try {
        parse_json_input("{\"a\": tru}", "X.json");
        fail();
    } catch (const std::runtime_error &e) {
        assert_null(std::strstr(e.what(), "json.exception"));
    }
    expect_error([] { parse_json_input(std::string("{\0\"\0a\0\"\0", 8), "U16.json"); },
                 "U16.json: is UTF-16 or UTF-32 text: save it as UTF-8");
    expect_error([] { parse_json_input("\xFF\xFE{\0}\0", "U16.json"); }, "UTF-16");

    // through the commands: PARAMS.json, a pose, the C-API-shaped options file
    const std::string twice =
        put("twice.json", R"({"format": "ballcal-params", "version": 1, "correction": "none",
                             "correction": "exact", "camera": {"fx": 1500, "fy": 1500, "cx": 639.5,
                             "cy": 511.5}})");
    expect(run("sphere detect " + P + ".png --params " + twice), 3,
           "twice.json: key 'correction' appears twice");
    expect(run("board flash " + twice + " --device unix:" + D + "/none.sock"), 3,
           "key 'correction' appears twice");
    const std::string fx2 =
        put("fx2.json", R"({"format": "ballcal-params", "version": 1, "camera": {"fx": 1500,
                             "fy": 1500, "cx": 639.5, "cy": 511.5, "fx": 900}})");
    expect(run("sphere detect " + P + ".png --params " + fx2), 3, "key 'camera.fx' appears twice");
    const std::string pose =
        put("pose2.json", R"({"rvec": [0, 0, 0], "tvec": [0, 0, 700], "tvec": [0, 0, 1]})");
    put("pos.csv", "x_mm,y_mm,z_mm\n0,0,0\n");
    expect(run("sphere ideal " + D + "/pos.csv --camera " + P + ".camera.yaml --pose " + pose), 3,
           "pose2.json: key 'tvec' appears twice");
}

// A camera's principal point far outside its frame is refused by the camera file's name (it was read, and
// refused later by the fixed-point conversion naming no file).
void test_camera_principal_point_range(void **)
{
    const std::string yaml = ballcal::read_input_file(P + ".camera.yaml");
    const size_t k = yaml.find("data:");
    assert_true(k != std::string::npos);
    std::string far = yaml;
    const std::string data = far.substr(k, far.find(']', k) - k);
    // [fx, 0, cx, 0, fy, cy, 0, 0, 1]: cx -> 1e9
    std::vector<std::string> v;
    std::string cur;
    for (char ch : data.substr(data.find('[') + 1)) {
        if (ch == ',') {
            v.push_back(cur);
            cur.clear();
        } else
            cur += ch;
    }
    v.push_back(cur);
    assert_int_equal(v.size(), 9);
    v[2] = " 1e9";
    std::string nd = "data: [";
    for (size_t i = 0; i < v.size(); i++) nd += (i ? "," : "") + v[i];
    far.replace(k, data.size(), nd);
    const std::string f = put("far.yaml", far);
    expect(run("sphere detect " + P + ".png --camera " + f), 3,
           "far.yaml: camera_matrix cx 1000000000 px is outside -1280..2560 px");
}

// A frame whose pixels never cross a manual threshold (within the depth: 200 on a frame of 100 and 150) is
// not an empty, unexplained result: `rejected` names the threshold (was: "spheres": [], "rejected": []).
void test_empty_result_explained(void **)
{
    std::string pgm = "P5\n64 64\n255\n";
    for (int y = 0; y < 64; y++)
        for (int x = 0; x < 64; x++) pgm += char((x - 32) * (x - 32) + (y - 32) * (y - 32) < 100 ? 150 : 100);
    const std::string f = put("dim.pgm", pgm);
    const std::string par =
        put("thr200.json", R"({"format": "ballcal-params", "version": 1, "detect": {"threshold": 200}})");
    const Run r = run("sphere detect " + f + " --params " + par + " --json");
    assert_int_equal(r.code, 0);
    const nlohmann::json j = nlohmann::json::parse(r.out.substr(r.out.find('{')));
    assert_int_equal(j["spheres"].size(), 0);
    assert_int_equal(j["rejected"].size(), 1);
    assert_non_null(std::strstr(j["rejected"][0]["reasons"][0].get<std::string>().c_str(),
                                "no region of the frame crosses the manual detect.threshold 200 DN"));
    expect(run("sphere detect " + f + " --params " + par), 0,
           "no region crosses the manual detect.threshold 200");
}

// A radius that puts a sphere beyond the core's 32.7 m of Q16 mm: no 3D centre, and the image centre kept
// (was: flagged no_center, u and v the ellipse centre's, 0.06 px off).
void test_far_sphere_keeps_its_centre(void **)
{
    auto first = [&](const std::string &args) {
        const Run r = run("sphere detect " + P + ".png --camera " + P + ".camera.yaml --json " + args);
        assert_int_equal(r.code, 0);
        return nlohmann::json::parse(r.out)["spheres"];
    };
    const nlohmann::json plain = first(""), far = first("--radius-mm 1000");
    assert_int_equal(plain.size(), far.size());
    int with3d = 0;
    for (size_t k = 0; k < far.size(); k++) {
        assert_true(far[k]["flags"].empty() || far[k]["flags"] == plain[k]["flags"]);
        assert_true(std::fabs(far[k]["u"].get<double>() - plain[k]["u"].get<double>()) < 1e-9);
        assert_true(std::fabs(far[k]["v"].get<double>() - plain[k]["v"].get<double>()) < 1e-9);
        with3d += far[k].contains("center_mm");
    }
    assert_true(with3d < int(far.size())); // at radius 1000 mm some lie beyond 32.7 m: no 3D centre, same u, v
}

// An unknown option is named with its command and, when one is near, the option meant (exit 2).
void test_unknown_option_named(void **)
{
    expect(run("board flash P.json --devce unix:x"), 2,
           "ballcal board flash: no option '--devce' (did you mean '--device'? ballcal board flash --help");
    const Run r = run("sphere detect x.pgm --treshold 5");
    expect(r, 2, "ballcal sphere detect: no option '--treshold' (ballcal sphere detect --help lists them)");
    assert_true(r.out.find("did you mean") == std::string::npos); // nothing near: no '--help' offered
    expect(run("sphere fit-correction p.csv -o x.json --max-lo-px 1"), 2, "did you mean '--max-loo-px'?");
}

// A params file names its correction; detect obeys it whatever else it holds (it used to take poly whenever a
// poly block was there: a file saying exact gave ellipse centres 0.1 px off, one saying none moved them 5
// px).
void test_params_correction_obeyed(void **)
{
    const ballcal::Camera c = ballcal::load_camera_yaml(P + ".camera.yaml");
    auto params = [&](const std::string &corr) {
        nlohmann::json j = {
            {"format", "ballcal-params"},
            {"version", 1},
            {"correction", corr},
            {"poly", {{"principal", {c.cx, c.cy}}, {"a", {0, 0, 0, 0, 0, 5}}, {"b", {0, 0, 0, 0, 0, 5}}}},
            {"camera",
             {{"fx", c.fx},
              {"fy", c.fy},
              {"cx", c.cx},
              {"cy", c.cy},
              {"width", c.width},
              {"height", c.height},
              {"distortion", c.dist}}}};
        return put("corr_" + corr + ".json", j.dump());
    };
    auto first = [&](const std::string &args) {
        const Run r = run("sphere detect " + P + ".png --json " + args);
        assert_int_equal(r.code, 0);
        return nlohmann::json::parse(r.out)["spheres"][0];
    };
    const nlohmann::json ex = first("--camera " + P + ".camera.yaml"); // exact, by the camera
    const nlohmann::json e = first("--params " + params("exact"));
    const nlohmann::json n = first("--params " + params("none"));
    const nlohmann::json pl = first("--params " + params("poly"));
    assert_true(std::fabs(e["u"].get<double>() - ex["u"].get<double>()) < 1e-9);
    assert_true(std::fabs(n["u"].get<double>() - n["ellipse"]["cx"].get<double>()) < 1e-9);
    // a6 = 5 px: the poly file's centre is 5 px out from the ellipse centre, away from the principal point
    assert_true(std::fabs(std::fabs(pl["u"].get<double>() - pl["ellipse"]["cx"].get<double>()) - 5) < 1e-3);
    // the option still wins over the file
    const nlohmann::json forced = first("--params " + params("poly") + " --correction none");
    assert_true(std::fabs(forced["u"].get<double>() - forced["ellipse"]["cx"].get<double>()) < 1e-9);
}

// fit-correction writes the board's file, nothing else in it; its report goes to --report.
void test_fit_correction_writes_a_board_file(void **)
{
    std::string csv = "u_ideal,v_ideal,u_measured,v_measured\n";
    for (int j = 0; j < 5; j++)
        for (int i = 0; i < 6; i++) {
            const double u = 40 + 260.0 * i, v = 30 + 240.0 * j, du = u - 695.5, dv = v - 519.5;
            csv += std::to_string(u - 2e-4 * du) + "," + std::to_string(v - 2e-4 * dv) + "," +
                   std::to_string(u) + "," + std::to_string(v) + "\n";
        }
    const std::string pairs = put("pairs.csv", csv);
    std::filesystem::remove(D + "/P.json");
    expect(run("sphere fit-correction " + pairs + " -o " + D + "/P.json"), 2, "--principal cx,cy is needed");
    assert_false(std::filesystem::exists(D + "/P.json"));
    const Run r = run("sphere fit-correction " + pairs + " --principal 695.5,519.5 -o " + D +
                      "/P.json --report " + D + "/F.json");
    expect(r, 0, "written");
    const ballcal::Params p = ballcal::load_params_json(D + "/P.json");
    assert_string_equal(p.correction.c_str(), "poly");
    assert_true(p.poly.has_value());
    const nlohmann::json f = nlohmann::json::parse(ballcal::read_input_file(D + "/F.json"));
    assert_int_equal(f["points"].get<int>(), 30);
    assert_true(f["loo_rms_px"].get<double>() < 0.01);
    // straight back into detect
    expect(run("sphere detect " + P + ".png --params " + D + "/P.json"), 0, "spheres");
    // a camera in, its principal point taken
    expect(run("sphere fit-correction " + pairs + " --camera " + P + ".camera.yaml -o " + D + "/PC.json"), 0,
           "principal (");
    const ballcal::Params pc = ballcal::load_params_json(D + "/PC.json");
    assert_true(pc.camera.has_value() && pc.camera->width == 1280);
}

// The board's RESULT is checked before it is believed: announced against carried, status against records,
// places against the sensor.
void test_result_contradictions(void **)
{
    static bc_result r; // 64 spheres: too big for the stack frame of a sanitized test
    std::memset(&r, 0, sizeof r);
    r.count = 2;
    for (int k = 0; k < 2; k++) {
        r.s[k].u = r.s[k].ellipse.cx = (100 + 50 * k) << 16;
        r.s[k].v = r.s[k].ellipse.cy = 200 << 16;
    }
    std::vector<uint8_t> buf(BC_RESULT_HEADER + 64 * BC_RESULT_RECORD);
    const int n = bc_result_encode(buf.data(), buf.size(), 7, 0, 0, 0, 1, &r, 0);
    assert_true(n > 0);
    buf.resize(size_t(n));
    const ballcal::ResultRecord ok = ballcal::parse_result(buf);
    ballcal::check_result(ok, 1392, 1040);
    assert_int_equal(ok.spheres.size(), 2);
    auto refused = [&](std::vector<uint8_t> b, const char *needle) {
        try {
            const ballcal::ResultRecord x = ballcal::parse_result(b);
            ballcal::check_result(x, 1392, 1040);
        } catch (const ballcal::LinkError &e) {
            if (!std::strstr(e.what(), needle)) {
                print_error("'%s' does not say '%s'\n", e.what(), needle);
                fail();
            }
            return;
        }
        print_error("not refused: %s\n", needle);
        fail();
    };
    std::vector<uint8_t> b = buf;
    b[22] = 64; // total
    refused(b, "RESULT of frame 7 contradicts itself: announces 64 spheres and carries 2");
    b = buf;
    b[22] = 200;
    refused(b, "announces 200 spheres");
    b = buf;
    b[19] = 3; // part 3 of 1
    refused(b, "part 3 of 1");
    b = buf;
    b[16] = uint8_t(BC_ERR_TIMEOUT & 0xFF), b[17] = uint8_t((BC_ERR_TIMEOUT >> 8) & 0xFF);
    refused(b, "with 2 spheres");
    b = buf;
    const uint32_t far = uint32_t(30000) << 16; // u 30000 px on a 1392-wide sensor
    std::memcpy(&b[BC_RESULT_HEADER], &far, 4);
    refused(b, "sphere 0 at u 30000");
}

// a fresh flash file: both slots empty, not "malformed"; board info says so (the chain tests/chains/
// correction.sh checks it on the sim board over the link)

} // namespace

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_duplicate_keys_refused_by_path),
        cmocka_unit_test(test_params_correction_obeyed),
        cmocka_unit_test(test_unknown_option_named),
        cmocka_unit_test(test_camera_principal_point_range),
        cmocka_unit_test(test_empty_result_explained),
        cmocka_unit_test(test_far_sphere_keeps_its_centre),
        cmocka_unit_test(test_fit_correction_writes_a_board_file),
        cmocka_unit_test(test_result_contradictions),
    };
    return cmocka_run_group_tests_name("contract", tests, nullptr, nullptr);
}
