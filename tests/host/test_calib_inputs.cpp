// Campaign 2 (issue 36, part A): the inputs of calibrate-wand and calibrate-camera as a user gets them wrong,
// run through the command line (build/test/ballcal). Each wrong input is refused (exit 3) by name with the
// figure that shows it, before anything is written to -o; right inputs give every export, and the length
// against the radii is reported. One small wand session (2 cameras, 640 x 480, f 700, 30 frames) and one
// small stage rig (2 cameras, 12 positions) serve every test.
#include <array>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>
#include <sys/wait.h>
#include <vector>

#include <nlohmann/json.hpp>

#include "camcal/camcal.h"
// cmocka last: its fail() macro would clash with the standard headers
#include "host_test_util.h"

using nlohmann::json;
namespace fs = std::filesystem;

namespace
{

const std::string D = "build/test/calib_inputs";
const std::string W = D + "/w";    // the wand session
const std::string RG = D + "/rig"; // the stage rig

json read_json(const std::string &path)
{
    return json::parse(std::ifstream(path));
}
void write_json(const std::string &path, const json &j)
{
    std::ofstream(path) << j.dump(1) << "\n";
}
// The wand session's WAND.json changed by `edit`, written beside it as NAME.json.
std::string variant(const std::string &name, const std::function<void(json &)> &edit)
{
    json j = read_json(W + "/wand.json");
    edit(j);
    const std::string p = W + "/" + name + ".json";
    write_json(p, j);
    return p;
}
// The figure after `key` in `text` (the first number following it), NAN when absent.
double figure_after(const std::string &text, const std::string &key)
{
    const size_t k = text.find(key);
    if (k == std::string::npos) return NAN;
    std::smatch m;
    const std::string rest = text.substr(k + key.size());
    if (!std::regex_search(rest, m, std::regex("[-+]?[0-9]+(\\.[0-9]+)?"))) return NAN;
    return std::stod(m.str());
}

} // namespace

// The session every wand test reads, and a right calibration of it with every export: the length the
// radii imply is reported within 3 sigma of the wand's; the pose, stereo and axis files are written, no
// staging folder is left, and the coverage warning names the plot written.
void test_wand_right_inputs_export_everything(void **)
{
    fs::remove_all(D);
    fs::create_directories(D);
    expect(run("sphere wand-simulate -o " + W +
               " --cameras 2 --separation-deg 40 --frames 30 --heldout 4 --width 640 --height 480 --f 700 "
               "--distance-mm 800"),
           0, {"30 frames (+4 held out)"});
    const Run r = run("sphere calibrate-wand " + W + "/wand.json -o " + W + "/cal --axis 2,9 --json");
    expect(r, 0, {"\"length_check\""});
    const json j = json::parse(r.out.substr(r.out.find('{')));
    const json &lc = j["length_check"];
    print_message("      the length against the radii: %.4f +- %.4f mm (the solve's 1 sigma), %.2f sigma "
                  "(1 sigma %.4f mm with the model's) from 250 mm\n",
                  lc["from_radii_mm"].get<double>(), lc["from_radii_sigma_mm"].get<double>(),
                  lc["sigmas"].get<double>(), lc["check_sigma_mm"].get<double>());
    assert_true(std::fabs(lc["from_radii_mm"].get<double>() - 250) < 0.2);
    assert_true(lc["from_radii_sigma_mm"].get<double>() > 0.005 &&
                lc["from_radii_sigma_mm"].get<double>() < 0.1);
    assert_true(lc["sigmas"].get<double>() < 3);
    assert_string_equal(lc["warning"].get<std::string>().c_str(), "");
    for (const char *f :
         {"cam0.yaml", "cam1.yaml", "cam0.pose.yaml", "cam1.pose.yaml", "cam0-cam1.stereo.yaml",
          "cam0.axis.pose.yaml", "cam1.axis.pose.yaml", "calibration.json", "views.csv", "frames.csv",
          "cam0_residuals.png", "cam1_uncertainty.png"})
        assert_true(fs::exists(W + "/cal/" + f));
    for (const auto &e : fs::directory_iterator(W)) assert_null(std::strstr(e.path().c_str(), ".partial-"));
    assert_string_equal(j["relative_poses"][0]["stereo_yaml"].get<std::string>().c_str(),
                        (W + "/cal/cam0-cam1.stereo.yaml").c_str());
    bool named = false; // the coverage warning names the plot -o wrote
    for (const auto &w : j["cameras"][0]["warnings"])
        named = named || w.get<std::string>().find("(the cells: " + W + "/cal/cam0_residuals.png)") !=
                             std::string::npos;
    assert_true(named);
    // what sphere ideal (and board session, the same reader) takes: the pose file written
    std::ofstream(W + "/one.csv") << "x_mm,y_mm,z_mm\n0,0,800\n";
    expect(run("sphere ideal " + W + "/one.csv --camera " + W + "/cal/cam1.yaml --pose " + W +
               "/cal/cam1.pose.yaml"),
           0, {"u_ideal"});
}

// Item 1: the bar's length 0.4 % off (251 mm for 250): the radii put the centres 250 mm apart, which the
// solve held at 251 mm would bend f to fit; refused naming WAND.json, both lengths and the 1 sigma, and
// nothing is written to -o.
void test_wand_length_against_radii(void **)
{
    const std::string p = variant("len251", [](json &j) { j["wand"]["lengths"][0]["mm"] = 251.0; });
    fs::remove_all(W + "/cal251");
    const Run r = run("sphere calibrate-wand " + p + " -o " + W + "/cal251");
    expect(r, 3,
           {(p + ": wand.lengths[0]: the bar's length, 251 mm").c_str(), "disagree: with the length free",
            "refused beyond 5 sigma", "check the radii"});
    const double implied = figure_after(r.out, "the outlines put the centres "),
                 sig = figure_after(r.out, "mm apart (");
    const double sigmas = figure_after(r.out, "%), ");
    print_message("      251 mm given: the radii put the centres %.3f mm apart (%+.3g %%), %.1f sigma\n",
                  implied, sig, sigmas);
    assert_true(std::fabs(implied - 250) < 0.2);
    assert_true(sigmas > 6);
    assert_false(fs::exists(W + "/cal251"));
}

// Item 5: a session that cannot start is named in about a second, before any solve: the length 10 % off,
// a radius off, one camera's images one frame late, an f_guess far off; and a frame id 1.5.
void test_wand_start_causes(void **)
{
    struct Case {
        std::string name;
        std::function<void(json &)> edit;
        std::vector<std::string> needles;
        const char *figure; // the figure the message names, and its truth
        double truth, tol;
    };
    const std::vector<Case> cases = {
        {"len275",
         [](json &j) { j["wand"]["lengths"][0]["mm"] = 275.0; },
         {"wand.lengths[0]: the bar's length and the balls' radii disagree", "not 275 mm",
          "(tested before the solve)"},
         "the outlines put the centres ",
         250,
         5},
        {"radA12",
         [](json &j) { j["wand"]["balls"][0]["radius_mm"] = 12.0; },
         {"wand.balls: ball A's radius: the outlines fit", "not 12 mm", "check A's radius"},
         "the outlines fit ",
         10,
         0.3},
        {"late",
         [](json &j) {
             json &fr = j["frames"];
             for (size_t k = 0; k + 1 < fr.size(); k++) fr[k]["images"]["cam1"] = fr[k + 1]["images"]["cam1"];
             fr.erase(fr.size() - 1);
         },
         {"cam1: its frames are out of step with cam0's by 1",
          "shows the bar where cam0 sees it in frame k+1"},
         "cameras fit ",
         5,
         5},
        {"fguess",
         [](json &j) { j["cameras"][0]["f_guess"] = 1200; },
         {"cam0: f_guess 1200 px is off: the bar's length fits f"},
         "fits f ",
         700,
         50},
    };
    for (const Case &c : cases) {
        const std::string p = variant(c.name, c.edit);
        const Run r = run("sphere calibrate-wand " + p + " -o " + W + "/cal_" + c.name);
        std::vector<const char *> n;
        for (const auto &x : c.needles) n.push_back(x.c_str());
        bool ok = r.code == 3;
        for (const char *x : n) ok = ok && r.out.find(x) != std::string::npos;
        if (!ok) {
            print_error("%s: exit %d, output:\n%s\n", c.name.c_str(), r.code, r.out.c_str());
            fail();
        }
        const double v = figure_after(r.out, c.figure);
        print_message("      %s: %s\n", c.name.c_str(), r.out.substr(0, 200).c_str());
        assert_true(std::fabs(v - c.truth) < c.tol);
        assert_false(fs::exists(W + "/cal_" + c.name));
    }
    const std::string p = variant("frac", [](json &j) { j["frames"][2]["frame"] = 1.5; });
    expect(run("sphere calibrate-wand " + p), 3,
           {(p + ": frames[2]: frame 1.5: a frame id must be a whole number").c_str()});
}

// Item 2: an observation given twice is refused by name in every solve: every frame listed again under new
// ids, a frame given another's images, a check frame that is a solve frame, one camera's image file
// copied under another name; in RIG.json an image listed twice in a CSV, or by two cameras.
void test_duplicated_observations(void **)
{
    std::string p = variant("twice", [](json &j) {
        const json fr = j["frames"];
        for (const auto &f : fr) {
            json g = f;
            g["frame"] = f["frame"].get<int>() + 100;
            j["frames"].push_back(g);
        }
    });
    expect(run("sphere calibrate-wand " + p), 3,
           {(p + ": frames[30] (frame 100): the image " + W +
             "/cam0/f0000.pgm (cam0) is frames[0] (frame 0)'s too")
                .c_str(),
            "shrink every 1 sigma"});
    p = variant("copyimg", [](json &j) { j["frames"][5]["images"] = j["frames"][3]["images"]; });
    expect(
        run("sphere calibrate-wand " + p), 3,
        {(p + ": frames[5] (frame 5): the image " + W + "/cam0/f0003.pgm (cam0) is frames[3] (frame 3)'s too")
             .c_str()});
    p = variant("checkdup", [](json &j) { j["check_frames"][1] = j["frames"][7]; });
    expect(
        run("sphere calibrate-wand " + p), 3,
        {(p +
          ": check_frames[1] (frame 7) is also frames[7]: a check frame must be one the solve does not use")
             .c_str()});
    p = variant("checkimg",
                [](json &j) { j["check_frames"][1]["images"]["cam1"] = j["frames"][7]["images"]["cam1"]; });
    expect(run("sphere calibrate-wand " + p), 3,
           {"check_frames[1] (frame 31): the image", "is frames[7] (frame 7)'s too"});
    p = variant("twocams",
                [](json &j) { j["frames"][4]["images"]["cam1"] = j["frames"][4]["images"]["cam0"]; });
    expect(run("sphere calibrate-wand " + p), 3,
           {"frames[4] (frame 4): its cameras cam0 and cam1 both name the image"});
    // the same pixels under another name: found when measured, before any solve or output
    fs::copy_file(W + "/cam1/f0002.pgm", W + "/cam1/copy.pgm", fs::copy_options::overwrite_existing);
    p = variant("copyfile", [](json &j) { j["frames"][6]["images"]["cam1"] = "cam1/copy.pgm"; });
    fs::remove_all(W + "/cal_copy");
    expect(run("sphere calibrate-wand " + p + " -o " + W + "/cal_copy"), 3,
           {(W + "/cam1/copy.pgm: (frame 6, cam1) holds the same pixels as " + W +
             "/cam1/f0002.pgm (frame 2, cam1)")
                .c_str()});
    assert_false(fs::exists(W + "/cal_copy"));
    // RIG.json: the rig every calibrate-camera test reads
    expect(run("sphere rig-simulate -o " + RG + " --cameras 2 --positions 12 --heldout 0"), 0,
           {"12 positions"});
    std::string csv;
    {
        std::ifstream f(RG + "/cam0.csv");
        std::stringstream ss;
        ss << f.rdbuf();
        csv = ss.str();
    }
    const size_t l2 = csv.find('\n', csv.find('\n') + 1); // the header and the first row
    std::ofstream(RG + "/twice.csv") << csv << csv.substr(csv.find('\n') + 1, l2 - csv.find('\n'));
    json rig = read_json(RG + "/rig.json");
    json rt = rig;
    rt["cameras"][0]["positions"] = "twice.csv";
    write_json(RG + "/rig_twice.json", rt);
    expect(run("sphere calibrate-camera " + RG + "/rig_twice.json"), 3,
           {(RG + "/twice.csv: line 14: the image cam0/p000.pgm is listed twice (line 2 too)").c_str()});
    json rc = rig;
    rc["cameras"][1]["positions"] = "cam0.csv";
    write_json(RG + "/rig_cams.json", rc);
    expect(run("sphere calibrate-camera " + RG + "/rig_cams.json"), 3,
           {"cameras[1]: the image", "cam0/p000.pgm is camera cam0's too"});
    // a copied image file in camera 1's CSV: refused when measured, and -o left unwritten
    fs::copy_file(RG + "/cam0/p003.pgm", RG + "/cam1/p003copy.pgm", fs::copy_options::overwrite_existing);
    std::string c1;
    {
        std::ifstream f(RG + "/cam1.csv");
        std::stringstream ss;
        ss << f.rdbuf();
        c1 = ss.str();
    }
    const size_t at = c1.find("cam1/p005.pgm");
    assert_true(at != std::string::npos);
    c1.replace(at, std::strlen("cam1/p005.pgm"), "cam1/p003copy.pgm");
    std::ofstream(RG + "/copy1.csv") << c1;
    json rcp = rig;
    rcp["cameras"][1]["positions"] = "copy1.csv";
    write_json(RG + "/rig_copy.json", rcp);
    fs::remove_all(RG + "/cal_copy");
    expect(run("sphere calibrate-camera " + RG + "/rig_copy.json -o " + RG + "/cal_copy"), 3,
           {"p003copy.pgm: (cam1) holds the same pixels as", "cam0/p003.pgm (cam0)"});
    assert_false(fs::exists(RG + "/cal_copy"));
}

// Item 3: options checked before anything is written: --axis frames that are not the solve's, the same frame
// twice, -o a file.
void test_options_before_output(void **)
{
    fs::remove_all(W + "/cal_axis");
    const Run r = run("sphere calibrate-wand " + W + "/wand.json --axis 999,1000 -o " + W + "/cal_axis");
    expect(r, 3, {(W + "/wand.json: --axis: no frame 999 among its frames").c_str()});
    assert_false(fs::exists(W + "/cal_axis"));
    expect(run("sphere calibrate-wand " + W + "/wand.json --axis 31,2 -o " + W + "/cal_axis"), 3,
           {"--axis: no frame 31 among its frames (it is a check frame"});
    expect(run("sphere calibrate-wand " + W + "/wand.json --axis 4,4 -o " + W + "/cal_axis"), 3,
           {"--axis: F1 and F2 are both frame 4"});
    assert_false(fs::exists(W + "/cal_axis"));
    std::ofstream(D + "/a_file") << "x\n";
    expect(run("sphere calibrate-wand " + W + "/wand.json -o " + D + "/a_file"), 3,
           {(D + "/a_file: -o: exists and is not a folder").c_str()});
    expect(run("sphere calibrate-camera " + RG + "/rig.json -o " + D + "/a_file"), 3,
           {(D + "/a_file: -o: exists and is not a folder").c_str()});
}

// Item 4: sphere detect --wand refuses the bent three-ball wand calibrate-wand refuses, with the same
// message.
void test_one_wand_validation(void **)
{
    const std::string p = variant("bent", [](json &j) {
        j["wand"]["balls"].push_back({{"name", "C"}, {"radius_mm", 12}});
        j["wand"]["lengths"] = json::array({{{"balls", {"A", "B"}}, {"mm", 100}},
                                            {{"balls", {"B", "C"}}, {"mm", 150}},
                                            {{"balls", {"A", "C"}}, {"mm", 200}}});
    });
    const char *bent =
        "wand.lengths: the three balls are not on one line (the longest length, 200 mm, is not the "
        "sum of the other two, 100 + 150 mm)";
    expect(run("sphere detect " + W + "/cam0/f0000.pgm --camera " + W + "/cam0.truth.yaml --wand " + p), 3,
           {(p + ": " + bent).c_str()});
    expect(run("sphere calibrate-wand " + p), 3, {(p + ": " + bent).c_str()});
    const std::string k = variant("key", [](json &j) { j["wand"]["balls"][0]["radius"] = 10; });
    expect(run("sphere detect " + W + "/cam0/f0000.pgm --camera " + W + "/cam0.truth.yaml --wand " + k), 3,
           {"unknown key 'wand.balls[0].radius'"});
}

// Item 6: calibrate-camera writes what calibrate-wand writes: each camera's pose file, which sphere ideal
// reads (board session's reader), and the pair's stereo YAML; without -o it names no plot; the plots'
// depths have their decimal.
void test_camera_exports(void **)
{
    fs::remove_all(RG + "/cal");
    const Run a = run("sphere calibrate-camera " + RG + "/rig.json");
    expect(a, 0, {"relative pose cam0 -> cam1"});
    assert_true(a.out.find(".png") == std::string::npos);
    assert_true(std::regex_search(a.out, std::regex("projection 1 sigma at [0-9]+\\.[0-9] mm")));
    const Run r = run("sphere calibrate-camera " + RG + "/rig.json -o " + RG + "/cal --json");
    expect(r, 0, {"\"stereo_yaml\""});
    for (const char *f : {"cam0.yaml", "cam0.pose.yaml", "cam1.pose.yaml", "cam0-cam1.stereo.yaml",
                          "calibration.json", "cam1_views.csv", "cam0_uncertainty.png"})
        assert_true(fs::exists(RG + "/cal/" + f));
    const json j = json::parse(r.out.substr(r.out.find('{')));
    assert_string_equal(j["cameras"][1]["pose"].get<std::string>().c_str(),
                        (RG + "/cal/cam1.pose.yaml").c_str());
    // the pose file images a stage point as calibration.json's camera and pose do
    const json &c1 = j["cameras"][1];
    std::ofstream(RG + "/pt.csv") << "x_mm,y_mm,z_mm\n10,-20,30\n";
    const Run id = run("sphere ideal " + RG + "/pt.csv --camera " + RG + "/cal/cam1.yaml --pose " + RG +
                       "/cal/cam1.pose.yaml --json");
    expect(id, 0, {"ideal_px"});
    const json ij = json::parse(id.out.substr(id.out.find('{')));
    ballcal::Camera cam;
    cam.width = 1392;
    cam.height = 1040;
    cam.fx = c1["fx"].get<double>();
    cam.fy = c1["fy"].get<double>();
    cam.cx = c1["cx"].get<double>();
    cam.cy = c1["cy"].get<double>();
    for (size_t q = 0; q < 5; q++) cam.dist[q] = c1["dist"][q].get<double>();
    const auto uv =
        ballcal::project_center(cam, c1["rvec_stage_to_camera"].get<std::array<double, 3>>(),
                                c1["tvec_stage_to_camera_mm"].get<std::array<double, 3>>(), {10, -20, 30});
    const double e =
        std::hypot(ij["ideal_px"][0][0].get<double>() - uv[0], ij["ideal_px"][0][1].get<double>() - uv[1]);
    print_message("      sphere ideal through cam1.pose.yaml: (%.4f, %.4f) px, %.2g px from "
                  "calibration.json's camera\n",
                  ij["ideal_px"][0][0].get<double>(), ij["ideal_px"][0][1].get<double>(), e);
    assert_true(e < 1e-6);
}

int main()
{
    const CMUnitTest tests[] = {
        cmocka_unit_test(test_wand_right_inputs_export_everything),
        cmocka_unit_test(test_wand_length_against_radii),
        cmocka_unit_test(test_wand_start_causes),
        cmocka_unit_test(test_duplicated_observations),
        cmocka_unit_test(test_options_before_output),
        cmocka_unit_test(test_one_wand_validation),
        cmocka_unit_test(test_camera_exports),
    };
    return cmocka_run_group_tests_name("calib_inputs", tests, nullptr, nullptr);
}
