// The `ballcal board` commands that talk to a board once (docs/SPEC-link.md): info, stats, read, flash,
// reset, trigger and stream, each connecting, making its link calls (board/board.h, board/link.h) and
// printing; and session and sim-rig, one call each to board/session.h and the text.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <iostream>

#include <unistd.h>

#include <nlohmann/json.hpp>

#include "ballcal/bc_le.h"
#include "board/board.h"
#include "board/session.h"
#include "common/exit_codes.h"
#include "common/camera.h"
#include "common/output.h"
#include "sphere/engine.h"

namespace ballcal::cli
{

using nlohmann::json;

namespace
{

std::atomic<bool> g_interrupted{false};
void on_sigint(int)
{
    g_interrupted = true;
}

} // namespace

int cmd_board_info(const BoardOpts &opts)
{
    BoardClient c = connect_board(opts.device);
    const BoardInfo i = parse_info(c.command(BC_MSG_INFO));
    const json j = info_json(i);
    if (opts.json_out) {
        std::cout << j.dump() << "\n";
        return 0;
    }
    std::printf("board %s, firmware %s, link protocol %d\n", i.board.c_str(),
                j["firmware"].get<std::string>().c_str(), i.protocol);
    std::printf("sensor %dx%d, %d bit; streaming %s\n", i.width, i.height, i.bits,
                i.streaming ? "on" : "off");
    if (i.factory)
        std::printf("parameters: FACTORY DEFAULTS (no valid slot: A %s, B %s)\n", slot_state(i.slot_err[0]),
                    slot_state(i.slot_err[1]));
    else
        std::printf("parameters: seq %u in slot %s (block v%d)\n", i.param_seq, i.slot == 0 ? "A" : "B",
                    i.pblock_version);
    return 0;
}

int cmd_board_stats(const BoardOpts &opts)
{
    BoardClient c = connect_board(opts.device);
    const auto s = parse_stats(c.command(BC_MSG_STATS));
    json j = json::object();
    for (const auto &kv : s) j[kv.first] = kv.second;
    if (opts.json_out)
        std::cout << j.dump() << "\n";
    else
        for (const auto &kv : s) std::printf("%-20s %u\n", kv.first.c_str(), kv.second);
    return 0;
}

int cmd_board_read(const BoardOpts &opts)
{
    BoardClient c = connect_board(opts.device);
    uint32_t seq = 0;
    const bc_params b = read_params(c, &seq);
    Params p = from_fixed(b);
    // the block holds no image size: the camera flashed is the sensor's (board flash checked it), so the
    // file written is one `board flash` and `sphere detect --params` take back with their size checks
    if (p.camera) {
        const BoardInfo i = parse_info(c.command(BC_MSG_INFO));
        p.camera->width = i.width;
        p.camera->height = i.height;
    }
    const json j = params_to_json(p);
    if (!opts.out.empty()) write_text_file(opts.out, j.dump(1) + "\n", "parameter file");
    if (opts.json_out) {
        std::cout << j.dump() << "\n"; // PARAMS.json itself on one line: `board flash` takes it back
        return 0;
    }
    std::printf("parameters seq %u: correction %s%s%s\n", seq, corr_name(b.correction),
                b.has_camera ? ", camera K and distortion set" : ", no camera",
                b.has_poly ? ", polynomial set" : "");
    std::printf("%s\n", j.dump(1).c_str());
    return 0;
}

int cmd_board_flash(const BoardOpts &opts)
{
    const Params p = load_params_json(opts.params);
    const bc_params b = to_fixed(p, opts.params);
    BoardClient c = connect_board(opts.device);
    check_against_board(p, parse_info(c.command(BC_MSG_INFO)), opts.params);
    const uint32_t seq = flash_params(c, b);
    const BoardInfo i = parse_info(c.command(BC_MSG_INFO));
    if (opts.json_out)
        std::cout << json({{"flashed", opts.params},
                           {"param_seq", seq},
                           {"slot", i.slot == 0 ? "A" : "B"},
                           {"verified", true}})
                         .dump()
                  << "\n";
    else
        std::printf("flashed %s: parameter seq %u in slot %s; read back and compared: identical\n",
                    opts.params.c_str(), seq, i.slot == 0 ? "A" : "B");
    return 0;
}

int cmd_board_reset(const BoardOpts &opts)
{
    BoardClient c = connect_board(opts.device);
    c.command(BC_MSG_RESET);
    if (opts.json_out)
        std::cout << json({{"reset", true}}).dump() << "\n";
    else
        std::printf("board reset: parameters reloaded from flash, counters cleared\n");
    return 0;
}

int cmd_board_trigger(const BoardOpts &opts)
{
    BoardClient c = connect_board(opts.device);
    const BoardInfo info = parse_info(c.command(BC_MSG_INFO));
    for (int k = 0; k < std::max(1, opts.count); k++) {
        const std::vector<uint8_t> a = c.command(BC_MSG_TRIGGER);
        size_t off = 0;
        const uint32_t frame = a.size() >= 4 ? bc_le_get32(a.data(), &off) : 0;
        ResultRecord r;
        if (!wait_frame(c, frame, r, 5000))
            throw LinkError(c.transport().name() + ": no result for triggered frame " +
                            std::to_string(frame));
        check_result(r, info.width, info.height);
        if (opts.json_out)
            std::cout << record_json(r).dump() << "\n";
        else {
            std::printf("frame %u: %zu spheres, %.2f ms%s%s\n", r.frame_seq, r.spheres.size(),
                        r.proc_us / 1000.0, r.status ? ", error: " : "",
                        r.status ? bc_strerror(r.status) : "");
            for (const auto &s : r.spheres)
                std::printf("  u %10.4f  v %10.4f  (ellipse %10.4f %10.4f)  %s\n", s.u, s.v, s.ecx, s.ecy,
                            s.flags ? "flagged" : "");
        }
    }
    return 0;
}

// Over 80 lines: one loop over the board's RESULT and LOG frames with its counters and the table they feed.
int cmd_board_stream(const BoardOpts &opts)
{
    BoardClient c = connect_board(opts.device);
    const BoardInfo info = parse_info(c.command(BC_MSG_INFO));
    const bool window = opts.trigger_delay_us >= 0 || opts.match_window_us > 0;
    std::vector<uint8_t> start(window ? 16 : 8);
    size_t off = 0;
    bc_le_put32(start.data(), &off, uint32_t(opts.period_us));
    bc_le_put32(start.data(), &off, uint32_t(opts.debounce_us));
    if (window) { // the pairing window (docs/timing.md); a delay of all ones or a window of 0 keeps the
                  // board's
        bc_le_put32(start.data(), &off,
                    opts.trigger_delay_us < 0 ? 0xFFFFFFFFu : uint32_t(opts.trigger_delay_us));
        bc_le_put32(start.data(), &off, uint32_t(opts.match_window_us));
    }
    c.command(BC_MSG_STREAM_START, start);
    std::signal(SIGINT, on_sigint);
    std::signal(SIGTERM, on_sigint);
    const auto t0 = std::chrono::steady_clock::now();
    auto last = t0;
    uint32_t frames = 0, spheres = 0, errors = 0, gaps = 0, prev = 0;
    bool have_prev = false;
    double worst_ms = 0;
    const bool table = !opts.json_out;
    const bool tty = isatty(STDOUT_FILENO) != 0; // a pipe or a file gets a line per update, not \r
    if (table)
        std::printf("%8s %8s %8s %9s %9s %7s %6s\n", "frames", "fps", "spheres", "proc ms", "worst ms",
                    "errors", "gaps");
    while (!g_interrupted && (opts.count <= 0 || int(frames) < opts.count)) {
        if (opts.seconds > 0 &&
            std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() > opts.seconds)
            break;
        LinkFrame f;
        if (!c.next_async(f, 200)) continue;
        if (f.type == BC_MSG_LOG) {
            static const char *lv[] = {"info", "warning", "error"};
            const LogRecord l = parse_log(f.payload);
            if (opts.json_out)
                std::cout << json({{"log", l.text}, {"level", lv[std::min(l.level, 2)]}}).dump() << "\n";
            else
                std::fprintf(stderr, "\nboard %s: %s\n", lv[std::min(l.level, 2)], l.text.c_str());
            continue;
        }
        if (f.type != BC_MSG_RESULT) continue;
        const ResultRecord r = parse_result(f.payload);
        {
            ResultRecord one = r; // one part at a time: the places of its own records
            one.total = int(one.spheres.size());
            check_result(one, info.width, info.height);
        }
        if (r.part == 0) {
            if (have_prev && r.frame_seq != prev + 1) gaps += r.frame_seq - prev - 1;
            prev = r.frame_seq;
            have_prev = true;
            frames++;
            if (r.status) errors++;
            worst_ms = std::max(worst_ms, r.proc_us / 1000.0);
        }
        spheres += uint32_t(r.spheres.size());
        if (opts.json_out) std::cout << record_json(r).dump() << "\n" << std::flush;
        const auto now = std::chrono::steady_clock::now();
        if (table && now - last > std::chrono::milliseconds(500)) {
            const double t = std::chrono::duration<double>(now - t0).count();
            std::printf("%s%8u %8.2f %8u %9.2f %9.2f %7u %6u%s", tty ? "\r" : "", frames, frames / t, spheres,
                        r.proc_us / 1000.0, worst_ms, errors, gaps, tty ? "" : "\n");
            std::fflush(stdout);
            last = now;
        }
    }
    c.command(BC_MSG_STREAM_STOP);
    const double t = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (table)
        std::printf("%s%u frames in %.1f s (%.2f fps), %u spheres, %u failed frames, %u sequence gaps\n",
                    tty ? "\n" : "", frames, t, t > 0 ? frames / t : 0.0, spheres, errors, gaps);
    if (frames == 0)
        std::fprintf(
            stderr,
            "ballcal: %s: no frame in %.1f s: the board sends one record per trigger, and nothing "
            "triggered it (check the stage's trigger line; the link takes one host at a time, so `board "
            "trigger` cannot run beside a stream: start the sim board with --rate)\n",
            opts.device.c_str(), t);
    return 0;
}

int cmd_board_session(const BoardOpts &opts)
{
    const BoardSession s = run_board_session(opts);
    if (!opts.out.empty()) write_board_session(s, opts.out);
    const json &j = s.summary;
    if (opts.json_out) {
        std::cout << j.dump() << "\n";
    } else {
        const json &board = j["board"], &fit = j["fit"];
        const size_t n = j["stage_positions"], ntest = j["test_positions"];
        std::printf(
            "session: %zu stage positions, %zu spheres (%zu calibration positions, %zu pairs; %zu test "
            "positions); the board showed the rig (median %.3f px from the predicted ellipse centres); "
            "board: %u frames, %u overruns, %.2f ms mean; %.1f s\n",
            n, j["spheres"].get<size_t>(), n - ntest, j["pairs"].get<size_t>(), ntest,
            j["rig_check_median_px"].get<double>(), board["frames"].get<uint32_t>(),
            board["overruns"].get<uint32_t>(), board["mean_us"].get<uint32_t>() / 1000.0,
            j["seconds"].get<double>());
        std::printf(
            "session: polynomial fit rms u %.4f v %.4f px, leave-one-out %.4f px; flashed with K as seq %u, "
            "read back and compared\n",
            fit["rms_u_px"].get<double>(), fit["rms_v_px"].get<double>(), fit["loo_rms_px"].get<double>(),
            j["poly"]["param_seq"].get<uint32_t>());
        std::printf(
            "session: on %d test spheres against their ideal points: uncorrected rms %.4f px, poly rms "
            "%.4f px, exact rms %.4f px\n",
            j["exact"]["n"].get<int>(), j["uncorrected"]["rms_px"].get<double>(),
            j["poly"]["rms_px"].get<double>(), j["exact"]["rms_px"].get<double>());
        size_t shown = 0;
        for (const auto &u : s.unpaired)
            if (shown++ < 10) std::printf("session: unpaired: %s\n", u.c_str());
        if (s.unpaired.size() > 10)
            std::printf("session: ... and %zu more unpaired (--json lists them all)\n",
                        s.unpaired.size() - 10);
    }
    return s.ok ? EXIT_OK_ : EXIT_NO_RESULT;
}

int cmd_board_sim_rig(const BoardOpts &opts)
{
    const SimRigFiles f = write_sim_rig(opts.scene, opts.out);
    if (opts.json_out)
        std::cout << json({{"positions", f.positions},
                           {"camera", f.camera},
                           {"pose", f.pose},
                           {"radius_mm", f.radius_mm},
                           {"stage_positions", f.stage_positions},
                           {"spheres_per_position", f.spheres_per_position}})
                         .dump()
                  << "\n";
    else
        std::printf("sim-rig: %s: %d stage positions x %d spheres of %.3g mm: %s/positions.csv, camera.yaml, "
                    "pose.yaml\n",
                    opts.scene.c_str(), f.stage_positions, f.spheres_per_position, f.radius_mm,
                    opts.out.c_str());
    return 0;
}

} // namespace ballcal::cli
