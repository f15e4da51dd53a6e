// `ballcal board ...` commands (docs/SPEC-link.md, docs/workflows.md).
#pragma once
#include <array>
#include <string>
#include <vector>

#include "board/link.h"

namespace ballcal
{

struct BoardOpts {
    std::string device = "usb"; // the capture board on USB (default ids); the sim board is unix:PATH
    std::string params, out, scene;
    std::string positions, camera, pose, trigger = "host", move; // board session
    double radius_mm = 0, gate_px = 3;
    bool cycle = false; // the stage repeats its positions (the sim board's does): no "extra frames"
    int count = 0, test_every = 3;
    double seconds = 0;
    long period_us = 0, debounce_us = 2000;
    long trigger_delay_us = -1, match_window_us = 0; // -1 / 0: the board's own (docs/timing.md)
    bool json_out = false;
};

BoardClient connect_board(const std::string &dev);
int cmd_board_info(const BoardOpts &o);
int cmd_board_stats(const BoardOpts &o);
int cmd_board_read(const BoardOpts &o);
int cmd_board_flash(const BoardOpts &o);
int cmd_board_reset(const BoardOpts &o);
int cmd_board_trigger(const BoardOpts &o);
int cmd_board_stream(const BoardOpts &o);
int cmd_board_session(const BoardOpts &o);
int cmd_board_sim_rig(const BoardOpts &o);
// Collects the RESULT parts of one frame (false after timeout_ms without all of them).
bool wait_frame(BoardClient &c, uint32_t frame, ResultRecord &out, int timeout_ms);

} // namespace ballcal
