// Line-scan acquisition through Aravis 0.8: the in-process fake camera
// (Fake_1) showing the project's renders, and a GigE Vision fake camera on
// loopback (arv_gv_fake_camera_new, real GVCP/GVSP over UDP). The frames that
// arrive are checked pixel for pixel; a missing trigger times out cleanly.
#include <cstdio>
#include <string>

#include <arv.h>

#include "linescan/acquire.h"
#include "common/image_io.h"
#include "studies/linescan_sim.h"
#include "board/link.h"
// cmocka last: its fail() macro would clash with the standard headers
#include "host_test_util.h"

using namespace ballcal;

namespace
{

Image render(int bits)
{
    LineSimSpec s;
    s.bits = bits;
    s.set_end_distortion(5);
    s.fill_defaults();
    return render_linescan_frame(s, s.stages_mm[4], 11).image;
}

int differing(const Image &a, const Image &src, int x_offset)
{
    int n = 0;
    for (uint32_t y = 0; y < a.height; y++)
        for (uint32_t x = 0; x < a.width; x++)
            n += a.at(x, y) != src.at(x + uint32_t(x_offset), y % src.height);
    return n;
}

void test_fake_camera_shows_renders(void **)
{
    for (int bits : {8, 16}) {
        const Image src = render(bits);
        const std::string path = "build/test/acquire_src_" + std::to_string(bits) + ".pgm";
        save_pgm(path, src);
        AcquireOptions o;
        o.device = "Fake_1";
        o.lines = 16;
        o.pixel_format = bits == 8 ? "Mono8" : "Mono16";
        o.inject = path;
        o.exposure_us = 2000;
        o.line_rate_hz = 800; // the fake is an area camera: 50 frames/s of 16 lines
        const Acquired a = acquire_linescan(o);
        print_message("      Fake_1 %s: %u x %u, exposure %.0f us, %.0f lines/s via %s\n",
                      o.pixel_format.c_str(), a.image.width, a.image.height, a.exposure_us, a.line_rate_hz,
                      a.line_rate_feature.c_str());
        assert_int_equal(a.image.width, 2048);
        assert_int_equal(a.image.height, 16);
        assert_int_equal(a.image.bits, bits);
        assert_int_equal(differing(a.image, src, 0), 0);
        assert_near(a.exposure_us, 2000, 1);
        assert_near(a.line_rate_hz, 800, 1);
        assert_string_equal(a.line_rate_feature.c_str(), "AcquisitionFrameRate");
    }
    // a region: 1024 px from 512, 4 lines (line y shows line y of the source)
    const Image src = render(8);
    save_pgm("build/test/acquire_src_8.pgm", src);
    AcquireOptions o;
    o.device = "Fake_1";
    o.lines = 4;
    o.width = 1024;
    o.x_offset = 512;
    o.inject = "build/test/acquire_src_8.pgm";
    const Acquired a = acquire_linescan(o);
    assert_int_equal(a.image.width, 1024);
    assert_int_equal(a.image.height, 4);
    assert_int_equal(differing(a.image, src, 512), 0);
}

void test_bad_requests_named(void **)
{
    AcquireOptions o;
    o.device = "NoSuchCamera";
    expect_error([&] { acquire_linescan(o); }, "NoSuchCamera: cannot open the camera");
    o.inject = "build/test/acquire_src_8.pgm";
    expect_error([&] { acquire_linescan(o); }, "--inject is for Aravis fake cameras only");
    o = AcquireOptions{};
    o.device = "Fake_1";
    o.width = 4000;
    expect_error([&] { acquire_linescan(o); }, "does not fit the sensor's 2048 px");
    o.width = 0;
    o.trigger = "Line7";
    expect_error([&] { acquire_linescan(o); }, "setting the trigger (Line7)");
    o.trigger = "none";
    o.pixel_format = "RGB8";
    expect_error([&] { acquire_linescan(o); }, "Mono8 or Mono16");
}

// A GigE Vision camera on loopback: Aravis's GV fake serves GVCP and GVSP on
// 127.0.0.1, and the acquisition goes through the real GigE Vision stack.
void test_gige_fake_on_loopback(void **)
{
    ArvGvFakeCamera *gv = arv_gv_fake_camera_new("127.0.0.1", "BALLCAL-GV1");
    assert_non_null(gv);
    ArvFakeCamera *fake = arv_gv_fake_camera_get_fake_camera(gv);
    FakeSource src;
    src.image = render(8);
    src.capacity = size_t(2048) * 16;
    arv_fake_camera_set_fill_pattern(
        fake,
        [](ArvBuffer *b, void *d, guint32, guint32, ArvPixelFormat) {
            fake_fill(b, *static_cast<FakeSource *>(d));
        },
        &src);
    AcquireOptions o;
    o.device = "127.0.0.1";
    o.lines = 16;
    o.timeout_ms = 5000;
    const Acquired a = acquire_linescan(o);
    print_message("      GigE Vision fake on loopback: %u x %u, %s, %d incomplete\n", a.image.width,
                  a.image.height, a.protocol.c_str(), a.incomplete);
    assert_string_equal(a.protocol.c_str(), "GigEVision");
    assert_int_equal(a.image.width, 2048);
    assert_int_equal(differing(a.image, src.image, 0), 0);
    // a trigger that never comes (the stage's encoder line is silent): a clean timeout, exit 5
    arv_fake_camera_set_trigger_frequency(fake, 0.01);
    o.trigger = "Line0";
    o.timeout_ms = 400;
    expect_error([&] { acquire_linescan(o); }, "127.0.0.1: no frame within 400 ms (trigger Line0");
    g_object_unref(gv);
}

} // namespace

int main()
{
    const CMUnitTest tests[] = {
        cmocka_unit_test(test_fake_camera_shows_renders),
        cmocka_unit_test(test_bad_requests_named),
        cmocka_unit_test(test_gige_fake_on_loopback),
    };
    return cmocka_run_group_tests_name("line-scan acquisition (Aravis)", tests, nullptr, nullptr);
}
