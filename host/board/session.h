// Gu 2012's calibration session on a capture board (board/session.cpp, docs/workflows.md): the rig's
// files in, three passes over the stage (uncorrected, the polynomial, the exact model) flashed and scored
// on held-out positions, a summary out. And the three rig files of a sim-board stage scene.
#pragma once
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "board/board.h"
#include "common/camera.h"

namespace ballcal
{

struct BoardSession {
    nlohmann::json summary;            // session.json's content, the command's --json line
    Params poly, exact;                // the two parameter sets flashed (PARAMS_poly.json, PARAMS_exact.json)
    std::vector<std::string> unpaired; // each unpaired sphere, described
    bool ok = false;                   // every pass scored spheres and no frame failed
};
// Runs the session the options describe (--positions, --camera, --pose, --radius-mm, --trigger, --move,
// --gate-px, --test-every, --device) on the board; throws a UsageError, an input error naming the file,
// a LinkError or a runtime_error naming what the board's frames showed.
BoardSession run_board_session(const BoardOpts &opts);
// session.json, PARAMS_poly.json and PARAMS_exact.json in `dir` (created).
void write_board_session(const BoardSession &s, const std::string &dir);

struct SimRigFiles {
    std::string positions, camera, pose; // the files written
    double radius_mm = 0;
    int stage_positions = 0, spheres_per_position = 0;
};
// A sim-board stage scene's rig as a user's would be: positions.csv, camera.yaml and pose.yaml in `dir`.
SimRigFiles write_sim_rig(const std::string &scene, const std::string &dir);

} // namespace ballcal
