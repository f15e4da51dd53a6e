// The command line: one registration function per command group, each adding its subcommands with a
// CLI11 callback that picks the command's body. main() parses, then runs the body chosen and maps
// its exceptions to the exit codes below (docs/workflows.md, "Exit codes").
#pragma once
#include <functional>
#include <memory>

#include <CLI/CLI.hpp>

namespace ballcal::cli
{

// Exit codes scripts can test. 1 is a command's own "ran, but the answer is bad" (a score with
// unmatched spheres, a verification that failed).
enum Exit { EXIT_OK_ = 0, EXIT_USAGE = 2, EXIT_INPUT = 3, EXIT_CORE = 4, EXIT_LINK = 5, EXIT_REFUSED = 6 };

// The body of the command the parse selected; empty until a subcommand's callback sets it.
using Run = std::function<int()>;

// Gives subcommand `c` an options struct O, kept alive by its callback, and body `f(const O &)` run
// after the parse. Returns the struct for the options to bind to.
template <class O, class F> O &command(CLI::App *c, Run &run, F f)
{
    auto o = std::make_shared<O>();
    c->callback([o, f, &run] { run = [o, f] { return f(*o); }; });
    return *o;
}

void add_sphere_commands(CLI::App &app, Run &run);    // sphere detect, render, score, bench, studies
void add_camcal_commands(CLI::App &sphere, Run &run); // sphere calibrate-camera, rig-simulate, rig-study
void add_linescan_commands(CLI::App &app, Run &run);  // linescan ...
void add_board_commands(CLI::App &app, Run &run);     // board ...

} // namespace ballcal::cli
