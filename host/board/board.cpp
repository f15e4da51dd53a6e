// The board client's use of the link (docs/SPEC-link.md): connecting, a frame's RESULT parts collected,
// INFO and RESULT as sphere detect's JSON, a parameter set checked against the board. The `ballcal board`
// commands are in cli/board_cmds.cpp; the calibration session is board/session.cpp.
#include "board/board.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>

#include <unistd.h>

#include <nlohmann/json.hpp>

#include "ballcal/bc_le.h"
#include "common/camera.h"
#include "common/exit_codes.h"
#include "common/input.h"
#include "common/output.h"
#include "common/stats.h"
#include "sphere/engine.h"
#include "board/link.h"

namespace ballcal
{

using nlohmann::json;

const char *corr_name(int c)
{
    return c == BC_CORR_EXACT ? "exact" : c == BC_CORR_POLY ? "poly" : "none";
}

// A slot's state at boot, as INFO reports it: ok, empty (never written) or why it was rejected.
const char *slot_state(int err)
{
    return err == 0 ? "ok" : err == BC_ERR_NOT_FOUND ? "empty" : bc_strerror(err);
}

json info_json(const BoardInfo &i)
{
    char fw[32];
    std::snprintf(fw, sizeof fw, "%d.%d.%d", i.fw_major, i.fw_minor, i.fw_patch);
    return {{"board", i.board},
            {"firmware", fw},
            {"protocol", i.protocol},
            {"param_seq", i.param_seq},
            {"param_slot", i.slot < 0 ? json("factory") : json(i.slot == 0 ? "A" : "B")},
            {"factory_defaults", i.factory},
            {"slot_errors", {slot_state(i.slot_err[0]), slot_state(i.slot_err[1])}},
            {"param_block_version", i.pblock_version},
            {"sensor", {{"width", i.width}, {"height", i.height}, {"bits", i.bits}}},
            {"streaming", i.streaming}};
}

json record_json(const ResultRecord &r)
{
    json s = json::array();
    for (const auto &p : r.spheres)
        s.push_back(
            {{"u", p.u},
             {"v", p.v},
             {"ellipse", {{"cx", p.ecx}, {"cy", p.ecy}}}, // sphere detect's names (the record has no axes)
             {"flags", flag_names(p.flags)},
             {"fit_rms_px", p.fit_rms_px},
             {"edge_points", p.edge_points},
             {"arc_coverage_deg", p.arc_deg},
             {"contrast", p.contrast},
             // the centre's 1 sigma from the outline fit (saturating at 1 px on the link), as sphere detect
             {"center_sigma_px",
              cov_sigma_max({p.sigma_u_px * p.sigma_u_px, p.rho * p.sigma_u_px * p.sigma_v_px,
                             p.sigma_v_px * p.sigma_v_px})},
             {"center_sigma_uv_px", {p.sigma_u_px, p.sigma_v_px}},
             {"center_rho", p.rho},
             {"polarity", p.polarity == BC_POL_DARK ? "dark" : "bright"}});
    json j = {{"frame", r.frame_seq},
              {"ts_us", r.ts_us},
              {"proc_us", r.proc_us},
              {"param_seq", r.param_seq},
              {"correction", corr_name(r.correction)},
              {"spheres", s}};
    if (r.nparts > 1) j["part"] = {r.part, r.nparts};
    if (r.status) j["error"] = bc_strerror(r.status);
    return j;
}

// Collects the RESULT parts of one frame.
bool wait_frame(BoardClient &c, uint32_t frame, ResultRecord &out, int timeout_ms)
{
    const auto end = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
    bool have = false;
    int parts = 0;
    for (;;) {
        const auto left =
            std::chrono::duration_cast<std::chrono::milliseconds>(end - std::chrono::steady_clock::now())
                .count();
        if (left <= 0) return have && parts == out.nparts;
        LinkFrame f;
        if (!c.next_async(f, int(left))) continue;
        if (f.type != BC_MSG_RESULT) continue;
        const ResultRecord r = parse_result(f.payload);
        if (r.frame_seq != frame) continue; // an older frame's record
        if (!have) {
            out = r;
            have = true;
        } else
            out.spheres.insert(out.spheres.end(), r.spheres.begin(), r.spheres.end());
        if (++parts == out.nparts) {
            check_result(out, 0, 0);
            return true;
        }
    }
}

BoardClient connect_board(const std::string &dev)
{
    return BoardClient(open_transport(dev));
}

// A parameter set that cannot work on this board is refused before it is flashed (exit 3, naming the
// file): a camera of another size, a threshold beyond the sensor's bit depth.
void check_against_board(const Params &p, const BoardInfo &i, const std::string &name)
{
    if (p.camera && (!p.camera->width || !p.camera->height))
        input_error(name,
                    "its camera has no image size (camera.width, camera.height): the board cannot check "
                    "that this camera is its sensor (" +
                        std::to_string(i.width) + "x" + std::to_string(i.height) +
                        "); give the size (sphere fit-correction --camera CAM.yaml writes it)");
    if (p.camera && i.width && i.height && (p.camera->width != i.width || p.camera->height != i.height))
        input_error(name, "its camera is " + std::to_string(p.camera->width) + "x" +
                              std::to_string(p.camera->height) + " but the board's sensor (" + i.board +
                              ") is " + std::to_string(i.width) + "x" + std::to_string(i.height) +
                              ": calibrate this camera, or flash to the board it belongs to");
    if (i.bits >= 8 && i.bits <= 16 && p.threshold > (1 << i.bits) - 1)
        input_error(name, "detect.threshold " + std::to_string(p.threshold) + " is beyond the board's " +
                              std::to_string(int(i.bits)) + "-bit pixels (at most " +
                              std::to_string((1 << i.bits) - 1) + "; 0 = automatic)");
}

} // namespace ballcal
