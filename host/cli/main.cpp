// ballcal: the host tool. `ballcal --help` lists the command groups; each group's commands are
// registered by its file in host/cli/ (docs/architecture.md, "The host").
#include <iostream>
#include <string>

#include <CLI/CLI.hpp>
#include <glog/logging.h>

#include "board/link.h"
#include "cli/cli.h"

#ifndef BALLCAL_VERSION
#define BALLCAL_VERSION "0.1.0"
#endif

int main(int argc, char **argv)
{
    using namespace ballcal::cli;
    // Ceres logs through glog; its findings (a rank-deficient covariance) are reported by the commands
    FLAGS_minloglevel = google::GLOG_FATAL;
    CLI::App app{"ballcal: calibration-grade sphere-centre and line-scan measurement (host tool)"};
    app.require_subcommand(1);
    app.set_version_flag("--version", std::string("ballcal ") + BALLCAL_VERSION);
    Run run;
    add_sphere_commands(app, run);
    add_linescan_commands(app, run);
    add_board_commands(app, run);
    try {
        app.parse(argc, argv);
    } catch (const CLI::ParseError &e) {
        return app.exit(e);
    }
    if (!run) return EXIT_OK_; // unreachable: every group requires a subcommand with a body
    try {
        return run();
    } catch (const ballcal::LinkError &e) {
        std::cerr << "ballcal: " << e.what() << "\n";
        return EXIT_LINK;
    } catch (const ballcal::BoardError &e) {
        std::cerr << "ballcal: the board refused: " << e.what() << "\n";
        return EXIT_REFUSED;
    } catch (const std::exception &e) {
        std::cerr << "ballcal: " << e.what() << "\n";
        return EXIT_INPUT;
    }
}
