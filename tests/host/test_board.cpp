// The sim firmware process and the host link client together: the real
// build/test/ballcal-fw (the sanitized build) on a Unix socket, flashed and read back by the host
// code, killed (SIGKILL) at random moments in the middle of flashes, and
// stopped with SIGTERM.
#include <chrono>
#include <csignal>
#include <cstring>
#include <cstdlib>
#include <exception>
#include <fstream>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include <fcntl.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <nlohmann/json.hpp>

#include "common/camera.h"
#include "board/board.h"
#include "board/link.h"
#include "board/session.h"
#include "sphere/correction.h"
// cmocka last: its fail() macro would clash with the standard headers
#include "host_test_util.h"

using namespace ballcal;

namespace
{

const std::string kDir = "build/test/board_tmp";
pid_t g_child = -1; // the firmware process of the running test, killed on a failure

pid_t start_fw(const std::string &sock, const std::string &flash, const std::vector<std::string> &extra = {})
{
    mkdir("build/test", 0755);
    mkdir(kDir.c_str(), 0755);
    unlink(sock.c_str()); // a killed firmware leaves its socket file behind
    const pid_t p = fork();
    if (p == 0) {
        const int devnull = open("/dev/null", O_WRONLY);
        dup2(devnull, 1);
        dup2(devnull, 2);
        std::vector<std::string> args = {"ballcal-fw", "--link", "unix:" + sock, "--flash", flash};
        args.insert(args.end(), extra.begin(), extra.end());
        std::vector<char *> argv;
        for (auto &a : args) argv.push_back(a.data());
        argv.push_back(nullptr);
        execv("build/test/ballcal-fw", argv.data());
        _exit(127);
    }
    g_child = p;
    for (int i = 0; i < 200; i++) { // wait for the socket
        struct stat st;
        if (stat(sock.c_str(), &st) == 0) break;
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return p;
}

// The socket file appears at bind(), a moment before listen(): retry briefly.
std::unique_ptr<Transport> connect_retry(const std::string &sock)
{
    for (int i = 0;; i++) {
        try {
            return open_unix(sock);
        } catch (const LinkError &) {
            if (i > 300) throw;
            std::this_thread::sleep_for(std::chrono::milliseconds(10));
        }
    }
}

bc_params params_with(int contrast)
{
    bc_params p;
    bc_params_default(&p);
    p.det.min_contrast = uint16_t(contrast);
    return p;
}

void test_kill_during_flash_keeps_committed(void **)
{
    const std::string sock = kDir + "/kill.sock", flash = kDir + "/kill.bin";
    unlink(flash.c_str());
    std::mt19937 rng(7);
    int committed = -1, intact = 0, cycles = 60, interrupted = 0, took_new = 0;
    pid_t fw = start_fw(sock, flash);
    {
        BoardClient c(connect_retry(sock));
        flash_params(c, params_with(21));
        committed = 21;
    }
    for (int k = 0; k < cycles; k++) {
        const int next = 30 + k;
        // Flash `next` while a killer fires after a random delay.
        std::thread killer([&] {
            std::this_thread::sleep_for(std::chrono::microseconds(rng() % 40000));
            kill(fw, SIGKILL);
        });
        bool done = false;
        try {
            BoardClient c(open_unix(sock), 100, 1);
            flash_params(c, params_with(next));
            done = true;
        } catch (const std::exception &) {
        }
        killer.join();
        waitpid(fw, nullptr, 0);
        fw = start_fw(sock, flash);
        BoardClient c(connect_retry(sock));
        uint32_t seq = 0;
        const bc_params b = read_params(c, &seq);
        const BoardInfo info = parse_info(c.command(BC_MSG_INFO));
        assert_false(info.factory); // never lost
        // The old set or the new one, intact; the new one whenever the host saw it verified.
        if (done) assert_int_equal(b.det.min_contrast, next);
        assert_true(b.det.min_contrast == committed || b.det.min_contrast == next);
        if (!done) interrupted++;
        if (b.det.min_contrast == next) took_new++;
        committed = b.det.min_contrast;
        intact++;
    }
    print_message(
        "      %d kills (%d before the host saw the flash verified): %d boots intact, %d with the new set\n",
        cycles, interrupted, intact, took_new);
    assert_true(interrupted > 5); // the kills did land inside flashes
    kill(fw, SIGTERM);
    int status = 0;
    waitpid(fw, &status, 0);
    assert_true(WIFEXITED(status));
    assert_int_equal(WEXITSTATUS(status), 0); // a clean stop on SIGTERM
    struct stat st;
    assert_int_not_equal(stat(sock.c_str(), &st), 0); // and the socket removed
}

void test_client_errors_are_clear(void **)
{
    expect_error([] { open_transport("serial:/dev/ttyX"); }, "not a device");
    expect_error([] { open_transport("usb:12345:1"); }, "16-bit hex");
    expect_error([] { open_transport("unix:" + kDir + "/nobody.sock"); }, "is ballcal-fw running");
    // a board's text reaches the terminal escaped: no cursor moves, no colours (issue 21)
    assert_string_equal(printable("sim\x1b[2J\x07\\ok\xff").c_str(), "sim\\x1b[2J\\x07\\\\ok\\xff");
    // an INFO reply (docs/SPEC-link.md: 21 bytes, then the name's length and the name) whose board name
    // carries an escape sequence
    const std::string name = "evil\x1b]0;title\x07";
    std::vector<uint8_t> p(21, 0);
    p.push_back(uint8_t(name.size()));
    p.insert(p.end(), name.begin(), name.end());
    assert_string_equal(parse_info(p).board.c_str(), "evil\\x1b]0;title\\x07");
}

void test_nak_reported_with_reason(void **)
{
    const std::string sock = kDir + "/nak.sock", flash = kDir + "/nak.bin";
    unlink(flash.c_str());
    const pid_t fw = start_fw(sock, flash);
    {
        BoardClient c(connect_retry(sock));
        std::vector<uint8_t> crc(4, 0);
        try {
            c.command(BC_MSG_COMMIT, crc);
            fail_msg("COMMIT of nothing was accepted");
        } catch (const BoardError &e) {
            assert_int_equal(e.code, BC_ERR_TOO_FEW);
            assert_non_null(std::strstr(e.what(), "incomplete"));
        }
        const BoardInfo i = parse_info(c.command(BC_MSG_INFO));
        assert_true(i.factory); // an erased chip: factory defaults, flagged
        // `board read --json` output is PARAMS.json itself: flash it back, read again, identical
        Params p;
        p.correction = "exact";
        p.camera = Camera{1392, 1040, 2000, 2000, 695.5, 519.5, {-0.05, 0, 0, 0, 0}};
        p.radius_mm = 15;
        flash_params(c, to_fixed(p, "test"));
        const std::string text = params_to_json(from_fixed(read_params(c))).dump(1);
        const uint32_t seq = flash_params(c, to_fixed(parse_params_json(text, "read.json"), "read.json"));
        assert_int_equal(seq, 2);
        const std::string again = params_to_json(from_fixed(read_params(c))).dump(1);
        assert_string_equal(text.c_str(), again.c_str());
    }
    // a set that cannot work on this board is refused before it is flashed (issue 21)
    BoardOpts bo;
    bo.device = "unix:" + sock;
    bo.params = kDir + "/small.json";
    std::ofstream(bo.params) << R"({"format":"ballcal-params","version":1,"correction":"exact",
        "camera":{"fx":800,"fy":800,"cx":319.5,"cy":239.5,"width":640,"height":480},"sphere_radius_mm":15})";
    expect(run("board flash --device unix:" + sock + " " + bo.params), 3,
           "small.json: its camera is 640x480 but the board's sensor");
    std::ofstream(bo.params)
        << R"({"format":"ballcal-params","version":1,"detect":{"threshold":300}})"; // 8-bit sim
    expect(run("board flash --device unix:" + sock + " " + bo.params), 3,
           "detect.threshold 300 is beyond the board's 8-bit pixels");
    {
        BoardClient c(connect_retry(sock));
        assert_int_equal(parse_info(c.command(BC_MSG_INFO)).param_seq, 2); // nothing was flashed
    }
    // `board trigger --json`: a sphere under sphere detect's names (issue 22: was ellipse_cx, ellipse_cy)
    {
        FILE *p =
            popen(("build/test/ballcal board trigger --json --device unix:" + sock + " 2>&1").c_str(), "r");
        std::string out;
        char buf[4096];
        size_t n;
        while ((n = fread(buf, 1, sizeof buf, p)) > 0) out.append(buf, n);
        const int st = pclose(p);
        assert_true(WIFEXITED(st) && WEXITSTATUS(st) == 0);
        const nlohmann::json j = nlohmann::json::parse(out.substr(0, out.find('\n')));
        assert_true(j["spheres"].size() > 0);
        assert_true(j["spheres"][0]["ellipse"]["cx"].is_number() &&
                    j["spheres"][0]["ellipse"]["cy"].is_number());
        assert_false(j["spheres"][0].contains("ellipse_cx"));
    }
    // a second firmware on the same link path refuses to start; the first keeps its socket
    {
        const std::string cmd =
            "build/test/ballcal-fw --link unix:" + sock + " --flash " + kDir + "/nak2.bin 2>&1";
        FILE *p = popen(cmd.c_str(), "r");
        char buf[512] = {0};
        const size_t n = fread(buf, 1, sizeof buf - 1, p);
        const int st = pclose(p);
        assert_true(WIFEXITED(st) && WEXITSTATUS(st) == 2);
        assert_non_null(std::strstr(std::string(buf, n).c_str(), "another ballcal-fw serves this link"));
        BoardClient c(connect_retry(sock));
        assert_int_equal(parse_info(c.command(BC_MSG_INFO)).param_seq, 2);
    }
    // a session given the files of a rig the board does not show (it runs its default scene): refused
    // after the uncorrected pass, before anything is fitted or flashed (was: exact rms 1.31 px, exit 0)
    {
        const SimRigFiles rig = write_sim_rig("boards/sim/scenes/stage_session.json", kDir + "/rig_other");
        bo.positions = rig.positions;
        bo.camera = rig.camera;
        bo.pose = rig.pose;
        bo.radius_mm = 15;
    }
    expect_error([&] { run_board_session(bo); }, "the board's frames do not show the rig of");
    {
        BoardClient c(connect_retry(sock));
        assert_int_equal(parse_info(c.command(BC_MSG_INFO)).param_seq, 3); // only the session's base set
    }
    kill(fw, SIGTERM);
    waitpid(fw, nullptr, 0);
}

// `board session` from what a real rig has (issue 22): the stage positions, the camera YAML and the pose,
// the scene's truth never read by the host (the rig files are written once by `board sim-rig`, and the
// session is scored against the ideal points they give). Host-triggered with a --move command, and
// triggered by the sim's own free-running stage (--trigger stage --cycle). Today's figures on this scene:
// poly 0.0067 px, exact 0.0041 px.
void test_session_from_rig_files(void **)
{
    const std::string scene = "boards/sim/scenes/stage_session.json";
    const SimRigFiles rig = write_sim_rig(scene, kDir + "/rig");
    assert_int_equal(rig.stage_positions, 32);
    BoardOpts bo;
    bo.positions = rig.positions;
    bo.camera = rig.camera;
    bo.pose = rig.pose;
    bo.radius_mm = 15;
    const std::string movelog = kDir + "/moves.txt";
    unlink(movelog.c_str());
    bo.move = "echo $BALLCAL_POSITION >> " + movelog;
    for (int mode = 0; mode < 2; mode++) {
        const std::string sock = kDir + "/sess" + std::to_string(mode) + ".sock",
                          flash = kDir + "/sess" + std::to_string(mode) + ".bin";
        unlink(flash.c_str());
        std::vector<std::string> extra = {"--scene", scene};
        if (mode == 1) {
            extra.push_back("--rate");
            extra.push_back("10"); // headroom for a loaded machine: see docs/robustness.md
            bo.trigger = "stage";
            bo.cycle = true;
            bo.move.clear();
            bo.seconds = 60;
        }
        const pid_t fw = start_fw(sock, flash, extra);
        bo.device = "unix:" + sock;
        bo.out = kDir + "/session" + std::to_string(mode);
        const BoardSession session = run_board_session(bo);
        assert_true(session.ok);
        write_board_session(session, bo.out);
        kill(fw, SIGTERM);
        waitpid(fw, nullptr, 0);
        std::ifstream f(bo.out + "/session.json");
        const nlohmann::json j = nlohmann::json::parse(f);
        print_message(
            "session (%s): %d pairs, rig check median %.3f px; on %d test spheres: uncorrected %.4f, poly "
            "%.4f, exact %.4f px; %zu unpaired\n",
            mode ? "stage-triggered" : "host-triggered", j["pairs"].get<int>(),
            j["rig_check_median_px"].get<double>(), j["exact"]["n"].get<int>(),
            j["uncorrected"]["rms_px"].get<double>(), j["poly"]["rms_px"].get<double>(),
            j["exact"]["rms_px"].get<double>(), j["unpaired"].size());
        assert_int_equal(j["pairs"].get<int>(), 264); // 22 calibration positions x 12 spheres, all paired
        assert_int_equal(j["exact"]["n"].get<int>(), 120);
        // Every sphere measured: none missing. One the core flags is reported unpaired ("flagged"), and
        // flat discs carry a false `shaded` flag at 11 in 24,000 (docs/accuracy.md): some 0.5 in the 1,152
        // of a session, so up to 4 are allowed (more: 3 in 10,000 sessions by chance).
        int flagged = 0;
        for (const auto &u : j["unpaired"]) {
            if (u["what"] != "flagged") fail_msg("%s", u["message"].get<std::string>().c_str());
            flagged++;
        }
        assert_true(flagged <= 4);
        assert_true(j["uncorrected"]["rms_px"].get<double>() > 0.05); // the bias the correction removes
        assert_true(j["poly"]["rms_px"].get<double>() < 0.009);
        assert_true(j["exact"]["rms_px"].get<double>() < 0.006);
        assert_int_equal(j["board"]["frames"].get<int>() >= 96, 1);
    }
    { // the --move command ran once per position and pass, in order
        std::ifstream f(movelog);
        int k = 0, v;
        while (f >> v) {
            assert_int_equal(v, k % 32);
            k++;
        }
        assert_int_equal(k, 96);
    }
    // a positions file out of order, and one with a wrong header: refused by line
    const std::string bad = kDir + "/bad_positions.csv";
    std::ofstream(bad) << "position,x_mm,y_mm,z_mm\n0,1,2,3\n2,1,2,3\n";
    expect_error([&] { load_session_positions(bad); },
                 "bad_positions.csv: line 3: position 2 after position 0");
    std::ofstream(bad) << "x,y,z\n1,2,3\n";
    expect_error([&] { load_session_positions(bad); }, "header must be position,x_mm,y_mm,z_mm");
}

} // namespace

int main()
{
    // an exception out of a test ends the process through std::terminate, past the cleanup below: the
    // firmware child (a 30 Hz stage that renders) would be left running, loading the machine
    std::set_terminate([] {
        if (g_child > 0) kill(g_child, SIGKILL);
        std::abort();
    });
    const CMUnitTest tests[] = {
        cmocka_unit_test(test_client_errors_are_clear),
        cmocka_unit_test(test_nak_reported_with_reason),
        cmocka_unit_test(test_kill_during_flash_keeps_committed),
        cmocka_unit_test(test_session_from_rig_files),
    };
    const int failed =
        cmocka_run_group_tests_name("board link (sim firmware process)", tests, nullptr, nullptr);
    if (g_child > 0 && kill(g_child, 0) == 0) { // a failed test left its firmware running
        kill(g_child, SIGKILL);
        waitpid(g_child, nullptr, 0);
    }
    return failed;
}
