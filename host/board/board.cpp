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

json info_json(const BoardInfo &info)
{
    char fw[32];
    std::snprintf(fw, sizeof fw, "%d.%d.%d", info.fw_major, info.fw_minor, info.fw_patch);
    return {{"board", info.board},
            {"firmware", fw},
            {"protocol", info.protocol},
            {"param_seq", info.param_seq},
            {"param_slot", info.slot < 0 ? json("factory") : json(info.slot == 0 ? "A" : "B")},
            {"factory_defaults", info.factory},
            {"slot_errors", {slot_state(info.slot_err[0]), slot_state(info.slot_err[1])}},
            {"param_block_version", info.pblock_version},
            {"sensor", {{"width", info.width}, {"height", info.height}, {"bits", info.bits}}},
            {"streaming", info.streaming}};
}

json record_json(const ResultRecord &record)
{
    json s = json::array();
    for (const auto &p : record.spheres)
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
    json j = {{"frame", record.frame_seq},
              {"ts_us", record.ts_us},
              {"proc_us", record.proc_us},
              {"param_seq", record.param_seq},
              {"correction", corr_name(record.correction)},
              {"spheres", s}};
    if (record.nparts > 1) j["part"] = {record.part, record.nparts};
    if (record.status) j["error"] = bc_strerror(record.status);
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
void check_against_board(const Params &params, const BoardInfo &info, const std::string &name)
{
    if (params.camera && (!params.camera->width || !params.camera->height))
        input_error(name,
                    "its camera has no image size (camera.width, camera.height): the board cannot check "
                    "that this camera is its sensor (" +
                        std::to_string(info.width) + "x" + std::to_string(info.height) +
                        "); give the size (sphere fit-correction --camera CAM.yaml writes it)");
    if (params.camera && info.width && info.height &&
        (params.camera->width != info.width || params.camera->height != info.height))
        input_error(name, "its camera is " + std::to_string(params.camera->width) + "x" +
                              std::to_string(params.camera->height) + " but the board's sensor (" +
                              info.board + ") is " + std::to_string(info.width) + "x" +
                              std::to_string(info.height) +
                              ": calibrate this camera, or flash to the board it belongs to");
    if (info.bits >= 8 && info.bits <= 16 && params.threshold > (1 << info.bits) - 1)
        input_error(name, "detect.threshold " + std::to_string(params.threshold) + " is beyond the board's " +
                              std::to_string(int(info.bits)) + "-bit pixels (at most " +
                              std::to_string((1 << info.bits) - 1) + "; 0 = automatic)");
}

} // namespace ballcal
