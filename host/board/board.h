// The board client above the link (docs/SPEC-link.md): the options the `ballcal board` commands take,
// connecting, a frame's results, INFO and RESULT as JSON, a parameter set checked against the board.
#pragma once
#include <array>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "board/link.h"
#include "common/camera.h"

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
// INFO and RESULT as the commands print them with --json (sphere detect's names; docs/SPEC-link.md).
nlohmann::json info_json(const BoardInfo &info);
nlohmann::json record_json(const ResultRecord &record);
// A parameter block's correction (BC_CORR_*) by name, and a slot's state at boot as INFO reports it.
const char *corr_name(int correction);
const char *slot_state(int err);
// A parameter set that cannot work on this board is refused before it is flashed (exit 3, naming the
// file `name`): a camera of another size, a threshold beyond the sensor's bit depth.
void check_against_board(const Params &params, const BoardInfo &info, const std::string &name);

// Collects the RESULT parts of one frame (false after timeout_ms without all of them).
bool wait_frame(BoardClient &c, uint32_t frame, ResultRecord &out, int timeout_ms);

} // namespace ballcal
