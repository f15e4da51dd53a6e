// make stress's scene generator (tools/povray/pov_stress.cpp): the same seed gives the same scene, and the
// truth of a small flat emissive scene is right: POV-Ray's render puts each sphere's light where the
// sphere's image, computed here from its 3D centre and radius, says it is.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "host_test_util.h"

namespace
{

const char *kGen = "build/bin/pov_stress";
const char *kDir = "build/test/stress";

std::string slurp(const std::string &path)
{
    std::ifstream f(path, std::ios::binary);
    std::ostringstream s;
    s << f.rdbuf();
    return s.str();
}

std::string sh_out(const std::string &cmd)
{
    FILE *p = popen((cmd + " 2>&1").c_str(), "r");
    std::string out;
    if (!p) return out;
    char buf[4096];
    size_t n;
    while ((n = fread(buf, 1, sizeof buf, p)) > 0) out.append(buf, n);
    if (pclose(p) != 0) {
        print_error("%s failed:\n%s\n", cmd.c_str(), out.c_str());
        fail();
    }
    return out;
}

// The centre of a sphere's image ellipse, px, for a pinhole camera f, (cx, cy): the tangent cone from the
// camera to the sphere cut by the image plane. Its axis is the ray through the centre C; the ellipse's
// centre lies on the line through the principal point and the projection of C, at the mean of the two
// points where the cone's extreme rays in that plane meet the image.
cv::Point2d ellipse_centre(const cv::Vec3d &C, double r, double f, double cx, double cy)
{
    const double d = cv::norm(C), half = std::asin(r / d);
    const double off = std::atan2(std::hypot(C[0], C[1]), C[2]); // the centre's angle off the axis
    const double rho = f * 0.5 * (std::tan(off + half) + std::tan(off - half));
    const double az = std::atan2(C[1], C[0]);
    return {cx + rho * std::cos(az), cy + rho * std::sin(az)};
}

void test_same_seed_same_scene(void **)
{
    // the whole draw of a full random scene (the first seed of the bench), without rendering
    const std::string a = sh_out(std::string(kGen) + " --seed 575348 --dry-run");
    const std::string b = sh_out(std::string(kGen) + " --seed 575348 --dry-run");
    const std::string c = sh_out(std::string(kGen) + " --seed 575349 --dry-run");
    assert_true(a == b);
    assert_true(a != c);
    const nlohmann::json j = nlohmann::json::parse(a);
    assert_true(j["spheres"].size() >= 1);
    // a render of the small scene twice: the same bytes
    const std::string d1 = std::string(kDir) + "/a", d2 = std::string(kDir) + "/b";
    sh_out("rm -rf " + d1 + " " + d2);
    sh_out(std::string(kGen) + " --seed 7 --preset test -o " + d1);
    sh_out(std::string(kGen) + " --seed 7 --preset test -o " + d2 + " --jobs 2");
    for (const char *f : {"/frame.png", "/truth.json", "/camera.yaml"}) {
        const std::string x = slurp(d1 + f), y = slurp(d2 + f);
        assert_true(!x.empty());
        if (x != y) {
            print_error("%s differs between two renders of seed 7\n", f);
            fail();
        }
    }
}

void test_truth_is_where_the_light_is(void **)
{
    const std::string d = std::string(kDir) + "/a";
    if (slurp(d + "/truth.json").empty()) sh_out(std::string(kGen) + " --seed 7 --preset test -o " + d);
    const nlohmann::json t = nlohmann::json::parse(slurp(d + "/truth.json"));
    const cv::Mat img = cv::imread(d + "/frame.png", cv::IMREAD_UNCHANGED);
    assert_true(!img.empty() && img.type() == CV_16U); // 16 bits: no rounding to speak of
    const auto &sc = t["scene"];
    const double f = sc["K"][0], cx = sc["K"][2], cy = sc["K"][3], bg = sc["bg"];
    assert_true(sc["noise"].get<double>() == 0.0);
    for (double k : sc["dist"]) assert_true(k == 0.0);
    assert_int_equal(t["spheres"].size(), 3);
    for (const auto &s : t["spheres"]) {
        const cv::Vec3d C(s["center_3d"][0], s["center_3d"][1], s["center_3d"][2]);
        const double r = s["radius"];
        // the truth's projection is the pinhole projection of the centre
        const double pu = f * C[0] / C[2] + cx, pv = f * C[1] / C[2] + cy;
        assert_true(std::fabs(s["proj"][0].get<double>() - pu) < 1e-9);
        assert_true(std::fabs(s["proj"][1].get<double>() - pv) < 1e-9);
        // the light's centroid (flat emission over a flat background, a symmetric blur) against the image
        // ellipse's centre computed here; the projection lies off it by the perspective, as it should
        const cv::Point2d e = ellipse_centre(C, r, f, cx, cy);
        // a disc of 4 px (6.7 blur sigma) beyond the outline: the scene keeps 7.8 px between spheres
        const double rad =
            std::max(s["semi_axes_px"][0].get<double>(), s["semi_axes_px"][1].get<double>()) + 4;
        double m = 0, mx = 0, my = 0;
        for (int y = int(e.y - rad); y <= int(e.y + rad); ++y)
            for (int x = int(e.x - rad); x <= int(e.x + rad); ++x) {
                if (std::hypot(x - e.x, y - e.y) > rad) continue;
                assert_true(x >= 0 && y >= 0 && x < img.cols && y < img.rows);
                const double w = img.at<uint16_t>(y, x) / 256.0 - bg;
                m += w;
                mx += w * x;
                my += w * y;
            }
        const double gx = mx / m, gy = my / m;
        const double err = std::hypot(gx - e.x, gy - e.y);
        std::printf("sphere r %.1f px: centroid - ellipse centre %.5f px; projection off it by %.4f px\n",
                    s["radius_px"].get<double>(), err, std::hypot(pu - e.x, pv - e.y));
        assert_true(err < 0.01);
        assert_true(std::hypot(s["ellipse_center_undistorted"][0].get<double>() - e.x,
                               s["ellipse_center_undistorted"][1].get<double>() - e.y) < 1e-6);
        // the light's amount: the ellipse's area times the sphere's level above the background
        const double area = M_PI * s["semi_axes_px"][0].get<double>() * s["semi_axes_px"][1].get<double>();
        assert_true(std::fabs(m / (s["level_dn"].get<double>() - bg) - area) < 0.01 * area);
        assert_true(s["eligible"].get<bool>());
    }
}

} // namespace

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_same_seed_same_scene),
        cmocka_unit_test(test_truth_is_where_the_light_is),
    };
    return cmocka_run_group_tests_name("stress", tests, nullptr, nullptr);
}
