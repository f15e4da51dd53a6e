// The board group's commands as the command line takes them (docs/SPEC-link.md, docs/workflows.md): info,
// stats, read, flash, reset, trigger, stream, session and sim-rig.
#include "cli/options.h"
#include "board/board.h"

namespace ballcal::cli
{

namespace
{

// A board subcommand: its own BoardOpts with the options every board command takes.
BoardOpts &board_command(CLI::App *c, Run &run, int (*body)(const BoardOpts &))
{
    BoardOpts &o = command<BoardOpts>(c, run, body);
    c->add_option(
         "--device", o.device,
         "usb[:VID:PID[:SERIAL]] (the capture board; hex, default ids 1d6b:0104) or unix:PATH (the sim "
         "board's socket, as given to ballcal-fw --link)")
        ->capture_default_str();
    c->add_flag("--json", o.json_out, "JSON output");
    return o;
}

} // namespace

// A table, over 80 lines by design: one statement per option of nine commands, in --help's order.
void add_board_commands(CLI::App *board, Run &run)
{
    board_command(
        board->add_subcommand("info", "firmware version, board, sensor format, parameter set in force"), run,
        cmd_board_info);
    board_command(
        board->add_subcommand(
            "stats",
            "counters: frames, overruns, trigger bounces, missed triggers, CRC errors, duplicates, timing"),
        run, cmd_board_stats);
    auto *rd = board->add_subcommand(
        "read", "read the board's parameters; --json prints PARAMS.json itself, so it can be flashed again");
    rd->add_option("-o,--out", board_command(rd, run, cmd_board_read).out, "also write PARAMS.json here");
    auto *fl = board->add_subcommand(
        "flash", "write PARAMS.json to the board's flash (chunked, committed to the inactive "
                 "slot), then read it back and compare; fails unless identical");
    fl->add_option("PARAMS", board_command(fl, run, cmd_board_flash).params,
                   "board parameter file (docs/formats.md)")
        ->required();
    board_command(
        board->add_subcommand("reset", "soft reset: reload the parameters from flash, clear counters"), run,
        cmd_board_reset);
    auto *tr = board->add_subcommand("trigger", "software trigger: capture, measure and print the result");
    tr->add_option("-n,--count", board_command(tr, run, cmd_board_trigger).count,
                   "number of triggers (default 1)")
        ->check(in(1, 1e6));
    auto *st = board->add_subcommand(
        "stream", "stream results: JSON Lines (--json) or a live table with rates; Ctrl-C stops");
    BoardOpts &so = board_command(st, run, cmd_board_stream);
    st->add_option("-n,--count", so.count, "stop after N frames (0 = until Ctrl-C)")->check(in(0, 1e9));
    st->add_option("--seconds", so.seconds, "stop after S seconds (0 = no limit)")->check(in(0, 1e7));
    st->add_option("--period-us", so.period_us,
                   "expected trigger period, for overrun and missed-trigger accounting (0 = unknown)")
        ->check(in(0, 1e9));
    st->add_option("--debounce-us", so.debounce_us, "trigger edges closer than this are bounces")
        ->check(in(0, 1e7))
        ->capture_default_str();
    st->add_option(
          "--trigger-delay-us", so.trigger_delay_us,
          "a trigger at e takes the first frame that started in [e + D, e + D + W] (docs/timing.md); "
          "default: the board's")
        ->check(in(0, 1e7));
    st->add_option("--match-window-us", so.match_window_us,
                   "W of that window: the exposure plus latency for a triggered camera, a frame period plus "
                   "twice the stamp jitter for a free-running one; default: the board's")
        ->check(in(1, 1e7));
    auto *se = board->add_subcommand(
        "session",
        "Gu 2012's sphere calibration session on any board (docs/workflows.md): measure every stage "
        "position, pair each sphere with its ideal point, fit the polynomial and flash it with K, then "
        "measure again (poly, then exact) and score the held-out positions against their ideal points");
    BoardOpts &sess = board_command(se, run, cmd_board_session);
    se->add_option("--positions", sess.positions,
                   "CSV position,x_mm,y_mm,z_mm: each sphere's centre in the stage frame at each stage "
                   "position, in the stage's order (or x_mm,y_mm,z_mm: one sphere per position)")
        ->required();
    se->add_option("--camera", sess.camera, "camera YAML (OpenCV FileStorage), e.g. from calibrate-camera")
        ->required();
    se->add_option("--pose", sess.pose,
                   "stage-to-camera pose: calibrate-camera's DIR/<camera>.pose.yaml (or its calibration.json "
                   "of one camera), or a YAML/JSON with rvec and tvec (docs/formats.md)")
        ->required();
    se->add_option("--radius-mm", sess.radius_mm, "the spheres' radius")->required()->check(in(0.01, 1e4));
    se->add_option("--trigger", sess.trigger,
                   "host: the host triggers each position (after --move); stage: the stage triggers the "
                   "board once per position, in the CSV's order")
        ->check(CLI::IsMember({"host", "stage"}))
        ->capture_default_str();
    se->add_option("--move", sess.move,
                   "with --trigger host: a shell command that moves the stage to position $BALLCAL_POSITION "
                   "(0, 1, ...) and returns once it is there; without it the board's stage is assumed to "
                   "step by itself (the sim board's does)");
    se->add_option("--seconds", sess.seconds, "with --trigger stage: how long a pass may take")
        ->check(in(1, 1e6))
        ->default_val(120);
    se->add_flag("--cycle", sess.cycle,
                 "with --trigger stage: the stage repeats its positions with no start the host can see (the "
                 "sim board's free-running stage): the first frame that clearly matches one position fixes "
                 "the order, and a failed frame waits for the next round; without it the first frame "
                 "streamed is position 0 and frames past the last position are counted as extra");
    se->add_option("--gate-px", sess.gate_px,
                   "a measured sphere pairs with the nearest ideal point within this distance (from where "
                   "its ellipse centre should be)")
        ->check(in(0.1, 100))
        ->capture_default_str();
    se->add_option("--test-every", sess.test_every, "hold out every Nth stage position for testing")
        ->check(in(2, 1000))
        ->capture_default_str();
    se->add_option("--out", sess.out, "folder for session.json and the flashed PARAMS files");
    auto *sr = board->add_subcommand(
        "sim-rig", "write a sim-board stage scene's rig files (positions.csv, camera.yaml, pose.yaml): what "
                   "a real rig has from its stage and calibrate-camera, for `board session` on the sim");
    BoardOpts &sro = command<BoardOpts>(sr, run, cmd_board_sim_rig);
    sr->add_flag("--json", sro.json_out, "JSON output");
    sr->add_option("SCENE", sro.scene, "the stage scene the sim board runs (ballcal-fw --scene)")->required();
    sr->add_option("-o,--out", sro.out, "folder to write")->required();
}

} // namespace ballcal::cli
