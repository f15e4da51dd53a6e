// What the files that register a group's commands share (cli/*_options.cpp), and the groups' entry points
// for the command table (cli/main.cpp). These files alone include CLI11: it is header-only, and each
// file that includes it pays about 4 s of compile at -O0 (its validators and error classes are
// compiled in each), so the command bodies (cli/*_cmds.cpp and the domains) see only their option structs.
#pragma once
#include <functional>
#include <memory>
#include <string>

#include <CLI/CLI.hpp>

#include "cli/commands.h"

namespace ballcal::cli
{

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

// A finite number in [lo, hi], for every numeric option: CLI::Range lets NaN through (every comparison
// with it is false) and says nothing of infinities. A value outside is a usage error (exit 2) naming
// the option, the value and the range.
CLI::Validator in(double lo, double hi);

// Each group's commands, added to the group's App in the order --help lists them.
void add_sphere_commands(CLI::App *sphere, Run &run); // detect ... ideal (sphere_options.cpp)
void add_camcal_commands(CLI::App *sphere, Run &run); // calibrate-camera ... rig-study (camcal_options.cpp)
void add_linescan_commands(CLI::App *linescan, Run &run); // linescan_options.cpp
void add_board_commands(CLI::App *board, Run &run);       // board_options.cpp

} // namespace ballcal::cli
