// `ballcal board ...`: the capture board over its link (docs/SPEC-link.md, docs/workflows.md).
#include "board/board.h"
#include "cli/cli.h"

namespace ballcal::cli
{

namespace
{
// A board subcommand: its own BoardOpts with the options every board command takes.
BoardOpts &board_command(CLI::App *c, Run &run, int (*body)(const BoardOpts &))
{
    BoardOpts &o = command<BoardOpts>(c, run, body);
    c->add_option("--device", o.device,
                  "unix:PATH (the sim board's socket) or usb[:VID:PID[:SERIAL]] (hex; default 1d6b:0104)")
        ->capture_default_str();
    c->add_flag("--json", o.json_out, "JSON output");
    return o;
}
} // namespace

void add_board_commands(CLI::App &app, Run &run)
{
    auto *board =
        app.add_subcommand("board", "talk to a capture board over its link: info, flash, read, stream, "
                                    "trigger, stats, reset, session (docs/SPEC-link.md)");
    board->require_subcommand(1);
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
                   "number of triggers (default 1)");
    auto *st = board->add_subcommand(
        "stream", "stream results: JSON Lines (--json) or a live table with rates; Ctrl-C stops");
    BoardOpts &so = board_command(st, run, cmd_board_stream);
    st->add_option("-n,--count", so.count, "stop after N frames (0 = until Ctrl-C)");
    st->add_option("--seconds", so.seconds, "stop after S seconds");
    st->add_option("--period-us", so.period_us,
                   "expected trigger period, for overrun and missed-trigger accounting (0 = unknown)");
    st->add_option("--debounce-us", so.debounce_us, "trigger edges closer than this are bounces")
        ->capture_default_str();
    auto *se = board->add_subcommand(
        "session",
        "sphere calibration session on the sim board: measure every stage position, fit Gu 2012's "
        "polynomial, flash it with K, measure again (poly, then exact), score against ground truth");
    BoardOpts &sess = board_command(se, run, cmd_board_session);
    se->add_option("--scene", sess.scene, "the stage scene the sim board runs (ballcal-fw --scene)")
        ->required();
    se->add_option("--test-every", sess.test_every, "hold out every Nth stage position for testing")
        ->capture_default_str();
    se->add_option("--out", sess.out, "folder for session.json and the flashed PARAMS files");
}

} // namespace ballcal::cli
