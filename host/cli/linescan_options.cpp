// The linescan group's commands as the command line takes them (docs/linescan.md): calibrate, project,
// simulate, study, acquire and score.
#include "cli/options.h"
#include "linescan/acquire.h"
#include "studies/linescan_sim.h"

namespace ballcal::cli
{

namespace
{

// linescan calibrate
void add_calibrate(CLI::App *ls, Run &run)
{
    auto *ls_cal = ls->add_subcommand(
        "calibrate",
        "calibrate from FRAMES.json (docs/linescan.md): exact cross-ratio features, the well-posed "
        "view-plane solve, refinement on the stripe positions, 1-sigma per parameter");
    auto &cal = command<LinescanCalibrateOpts>(ls_cal, run, cmd_linescan_calibrate);
    ls_cal->add_option("FRAMES", cal.frames, "FRAMES.json: {pattern, frames: [{image, stage_mm}]}")
        ->required();
    ls_cal->add_option("-o,--out", cal.out, "MODEL.json to write");
    ls_cal
        ->add_option(
            "--distortion", cal.calib.distortion,
            "radial (k1, k2 of OpenCV's model on the line, refined jointly; p2 stays 0, since a line "
            "camera cannot tell it from a rotation and a shift of u0), paper (Wang 2014's eq. 11 k0, "
            "k1, p by its Fig. 3 iteration) or none")
        ->check(CLI::IsMember({"none", "radial", "paper"}))
        ->capture_default_str();
    ls_cal
        ->add_option("--features", cal.calib.features,
                     "exact (cross-ratios, scan line fitted; refinement on the stripe lines) or paper ("
                     "Wang 2014's eq. 3 ratios and Table 1; refinement on those points, eq. 25)")
        ->check(CLI::IsMember({"exact", "paper"}))
        ->capture_default_str();
    ls_cal->add_option("--plot", cal.plot, "PNG: the projection uncertainty across the line");
    ls_cal
        ->add_option("--max-rms-px", cal.calib.max_rms_px,
                     "refuse (exit 3, no model written) a solve that leaves more residual rms than this")
        ->check(in(1e-4, 1e3))
        ->capture_default_str();
    ls_cal
        ->add_option("--max-rejected", cal.calib.max_rejected_share,
                     "the largest share of frames the robust solve may leave out (each is named); more is "
                     "refused (exit 3)")
        ->check(in(0, 0.5))
        ->capture_default_str();
    ls_cal->add_flag("--json", cal.json_out, "JSON output (the model, warnings, DLT rank)");
}

// linescan project
void add_project(CLI::App *ls, Run &run)
{
    auto *ls_proj = ls->add_subcommand("project", "project world points with a line-scan model");
    auto &proj = command<LinescanModelOpts>(ls_proj, run, cmd_linescan_project);
    ls_proj->add_option("--camera", proj.model, "MODEL.json from linescan calibrate")->required();
    ls_proj->add_option("POINTS", proj.points, "POINTS.json: {points_mm: [[X,Y,Z], ...]}")->required();
    ls_proj->add_flag("--json", proj.json_out, "JSON output: {u: [...], plane_distance_mm: [...]}");
}

// linescan simulate
void add_simulate(CLI::App *ls, Run &run)
{
    auto *ls_sim = ls->add_subcommand(
        "simulate", "render line-scan frames of the stripe pattern on a stage grid, with ground truth "
                    "(frames.json, pattern.json, truth.json; docs/linescan.md)");
    auto &sim = command<LineSimCmd>(ls_sim, run, run_linescan_simulate);
    LineSimSpec &sim_spec = sim.c.spec;
    ls_sim->add_option("-o,--out", sim.c.dir, "directory to write")->required();
    ls_sim->add_option("--width", sim_spec.width, "pixels on the line")
        ->check(in(64, 65536))
        ->capture_default_str();
    ls_sim->add_option("--lines", sim_spec.lines, "lines per frame (the same scan, fresh noise)")
        ->check(in(1, 4096))
        ->capture_default_str();
    ls_sim->add_option("--bits", sim_spec.bits, "8 or 16")
        ->check(CLI::IsMember({8, 16}))
        ->capture_default_str();
    ls_sim->add_option("--f", sim_spec.f, "focal length, px")->check(in(10, 1e6))->capture_default_str();
    ls_sim->add_option("--u0", sim_spec.u0, "principal point, px")
        ->check(in(-1e5, 1e5))
        ->capture_default_str();
    ls_sim
        ->add_option("--rot-deg", sim.rot,
                     "camera rotation rx ry rz, deg (R = Rz Ry Rx; ry tilts the pattern against the line); "
                     "default 1 -0.5 0.7")
        ->expected(3)
        ->check(in(-90, 90));
    ls_sim->add_option("--T-mm", sim.T, "camera translation, mm (Xc = R Xw + T); default -100 -45 1100")
        ->expected(3)
        ->check(in(-1e6, 1e6));
    ls_sim->add_flag("--aim", sim.aim,
                     "change T so that the default target stays centred under --rot-deg (tilt studies)");
    ls_sim->add_option("--k1", sim_spec.k1, "radial k1 on the normalised coordinate")
        ->check(in(-10, 10))
        ->capture_default_str();
    ls_sim->add_option("--k2", sim_spec.k2, "radial k2")->check(in(-100, 100))->capture_default_str();
    ls_sim
        ->add_option("--end-distortion-px", sim.end_px,
                     "set k1 so that the line's farther end moves by this many px (overrides --k1/--k2)")
        ->check(in(-1000, 1000));
    ls_sim->add_option("--noise", sim_spec.noise_dn, "Gaussian noise per pixel, DN")
        ->check(in(0, 1000))
        ->capture_default_str();
    ls_sim->add_option("--blur", sim_spec.blur_px, "Gaussian blur sigma, px")
        ->check(in(0, 20))
        ->capture_default_str();
    ls_sim->add_option("--vignetting", sim_spec.vignetting, "relative illumination fall-off at the ends")
        ->check(in(0, 0.95))
        ->capture_default_str();
    ls_sim->add_option("--seed", sim_spec.seed, "noise seed")->capture_default_str();
    ls_sim->add_flag("--json", sim.c.json_out, "JSON output");
}

// linescan study
void add_study(CLI::App *ls, Run &run)
{
    auto *ls_study = ls->add_subcommand(
        "study",
        "studies on the project's renders: montecarlo (reported 1 sigma against the observed spread), "
        "tilt (Wang 2014's eq. 3 features against the exact ones), parallelism (Wang 2014's eq. 20-24 "
        "against direct projection)");
    auto &study = command<LineStudyOpts>(ls_study, run, cmd_linescan_study);
    ls_study->add_option("STUDY", study.which, "montecarlo | tilt | parallelism")
        ->required()
        ->check(CLI::IsMember({"montecarlo", "tilt", "parallelism"}));
    ls_study->add_option("--trials", study.trials, "renders (montecarlo; tilt uses trials/20 per tilt)")
        ->check(in(1, 1e6))
        ->capture_default_str();
    ls_study->add_option("--plot", study.plot, "PNG to write");
    ls_study->add_flag("--json", study.json_out, "JSON output");
}

// linescan acquire
void add_acquire(CLI::App *ls, Run &run)
{
    auto *ls_acq = ls->add_subcommand(
        "acquire",
        "grab one line-scan frame (W x N lines) through Aravis: GigE Vision, USB3 Vision, or Aravis's "
        "fake camera (Fake_1); exit 5 when the camera is missing, refuses a setting or times out");
    auto &ac = command<AcquireCmdOpts>(ls_acq, run, cmd_linescan_acquire);
    AcquireOptions &acq = ac.acquire;
    ls_acq
        ->add_option("--device", acq.device,
                     "Aravis device id (arv-tool-0.8 lists them), e.g. Fake_1 or an IP")
        ->required();
    ls_acq->add_option("--lines", acq.lines, "lines in the frame")
        ->check(in(1, 65536))
        ->capture_default_str();
    ls_acq->add_option("--width", acq.width, "pixels (0: the sensor's width)")
        ->check(in(0, 65536))
        ->capture_default_str();
    ls_acq->add_option("--x-offset", acq.x_offset, "first pixel")->check(in(0, 65535))->capture_default_str();
    ls_acq->add_option("--pixel-format", acq.pixel_format, "Mono8 or Mono16")
        ->check(CLI::IsMember({"Mono8", "Mono16"}))
        ->capture_default_str();
    ls_acq->add_option("--exposure-us", acq.exposure_us, "exposure time, us (0: leave the camera's)")
        ->check(in(0, 1e8));
    ls_acq
        ->add_option("--line-rate-hz", acq.line_rate_hz,
                     "line rate (AcquisitionLineRate; on area-mode cameras the frame rate = rate / lines)")
        ->check(in(0, 1e7));
    ls_acq
        ->add_option("--trigger", acq.trigger,
                     "none (free run), software, or a trigger source such as Line0/Line1 (the stage encoder)")
        ->capture_default_str();
    ls_acq->add_option("--timeout-ms", acq.timeout_ms, "give up after this long without a frame")
        ->check(in(1, 3.6e6))
        ->capture_default_str();
    ls_acq->add_option("--inject", acq.inject,
                       "fake cameras only: a PGM/PNG the fake sensor shows (tests, make run); the frame that "
                       "arrives is compared with it pixel for pixel");
    ls_acq->add_option("-o,--out", ac.out, "FRAME.pgm to write")->required();
    ls_acq->add_flag("--json", ac.json_out, "JSON output");
}

// linescan score
void add_score(CLI::App *ls, Run &run)
{
    auto *ls_score =
        ls->add_subcommand("score", "a line-scan model against ground truth: f and u0 errors, and the "
                                    "model's projection of the true crossings against their images");
    auto &score = command<LinescanModelOpts>(ls_score, run, cmd_linescan_score);
    ls_score->add_option("MODEL", score.model, "MODEL.json")->required();
    ls_score->add_option("--truth", score.truth, "truth.json (f_px, u0, frames of {world_mm, u})")
        ->required();
    ls_score->add_flag("--json", score.json_out, "JSON output");
}

} // namespace

void add_linescan_commands(CLI::App *ls, Run &run)
{
    add_calibrate(ls, run);
    add_project(ls, run);
    add_simulate(ls, run);
    add_study(ls, run);
    add_acquire(ls, run);
    add_score(ls, run);
}

} // namespace ballcal::cli
