// ballcal: the host tool's command table and main(). Each group's commands and options are registered by
// its own file (cli/<group>_options.cpp, through cli/options.h); their bodies are in cli/*_cmds.cpp and
// the domains. Here: the groups, the usage errors a mistyped word gets, and the exit codes.
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <iostream>
#include <malloc.h>
#include <sstream>
#include <string>
#include <vector>

#include "board/board.h"
#include "board/link.h"
#include "cli/options.h"
#include "common/ceres_log.h"
#include "common/input.h"
#include "common/printable.h"

#ifndef BALLCAL_VERSION
#define BALLCAL_VERSION "0.1.0"
#endif

namespace ballcal::cli
{

CLI::Validator in(double lo, double hi)
{
    auto num = [](double v) {
        std::string t = std::to_string(v);
        t.erase(t.find_last_not_of('0') + 1);
        if (!t.empty() && t.back() == '.') t.pop_back();
        return t;
    };
    const std::string range = "[" + num(lo) + ", " + num(hi) + "]";
    return CLI::Validator(
        [lo, hi, range](std::string &s) -> std::string {
            char *end = nullptr;
            const double v = std::strtod(s.c_str(), &end);
            if (end == s.c_str() || *end != '\0' || !std::isfinite(v))
                return "'" + s + "' is not a finite number";
            if (v < lo || v > hi) return s + " is outside " + range;
            return {};
        },
        range);
}

namespace
{

// The command table: each group, what its --help says it is for, and the files that register its
// commands, in the order --help lists them.
struct Group {
    const char *name, *what;
    void (*add[2])(CLI::App *group, Run &run);
};
const Group groups[] = {
    {"sphere", "sphere targets", {add_sphere_commands, add_camcal_commands}},
    {"linescan", "line-scan cameras", {add_linescan_commands, nullptr}},
    {"board", "a capture board over its link (docs/SPEC-link.md)", {add_board_commands, nullptr}},
};

// A group's description names every command in it, from what was registered (so --help cannot omit one).
void list_commands(CLI::App *group, const std::string &what)
{
    std::string d = what + ": ";
    for (const CLI::App *c : group->get_subcommands([](CLI::App *c) { return !c->get_name().empty(); }))
        d += c->get_name() + ", ";
    d.resize(d.size() - 2);
    group->description(d);
}

// A mistyped command (`sphere detek`): CLI11 takes the word for a positional and says only "A
// subcommand is required". Names the word, the group and the nearest command instead; false when the
// command words are all known.
bool unknown_command(CLI::App &app, int argc, char **argv)
{
    CLI::App *group = &app;
    std::string path = "ballcal";
    for (int i = 1; i < argc && group; i++) {
        const std::string w = argv[i];
        if (w.empty() || w[0] == '-') return false;
        // option groups are nameless subcommands to CLI11: not commands
        const auto subs = group->get_subcommands([](CLI::App *c) { return !c->get_name().empty(); });
        if (subs.empty()) return false;
        std::vector<std::string> names;
        CLI::App *next = nullptr;
        for (CLI::App *c : subs) {
            names.push_back(c->get_name());
            if (c->get_name() == w) next = c;
        }
        if (!next) {
            std::string all;
            for (const auto &n : names) all += (all.empty() ? "" : ", ") + n;
            std::cerr << path << ": no command '" << printable(w) << "' (did you mean '"
                      << nearest_name(w, names) << "'? the commands: " << all << ")\n";
            return true;
        }
        path += " " + w;
        group = next;
    }
    return false;
}

// A mistyped option (`sphere detect --treshold 5`): CLI11 says "The following arguments were not expected".
// Names the command, the word and the command's nearest option instead; false when no word starts with '-'.
bool unknown_option(CLI::App &app)
{
    CLI::App *cur = &app;
    std::string path = "ballcal";
    std::string cmd; // the command's words, for "ballcal sphere detect: ..."
    for (;;) {
        const auto subs = cur->get_subcommands();
        if (subs.empty()) break;
        cur = subs[0];
        if (!cur->get_name().empty()) cmd += " " + cur->get_name();
    }
    path += cmd;
    std::vector<std::string> names; // long names, without their dashes
    for (const CLI::Option *op : cur->get_options())
        for (const auto &l : op->get_lnames()) names.push_back(l);
    for (const std::string &w : cur->remaining()) {
        if (w.size() < 2 || w[0] != '-') continue;
        const std::string key = w.substr(0, w.find('='));
        const std::string bare = key.substr(key.find_first_not_of('-'));
        size_t d = 0;
        const std::string near = nearest_name(bare, names, &d);
        // a suggestion only when it is near (an edit for each 3 letters): `--treshold` is no `--help`
        const bool close = !near.empty() && d <= std::max<size_t>(2, bare.size() / 3);
        std::cerr << path << ": no option '" << printable(key) << "' ("
                  << (close ? "did you mean '--" + near + "'? " : std::string()) << path
                  << " --help lists them)\n";
        return true;
    }
    return false;
}

} // namespace

} // namespace ballcal::cli

int main(int argc, char **argv)
{
    using namespace ballcal;
    using namespace ballcal::cli;
    quiet_ceres_logging();
    // Frames are megabytes each: glibc would map each buffer afresh (above its mmap threshold) and hand
    // it back at free, so every frame of a batch paid its page faults again (half of `sphere detect`'s
    // time on 1392 x 1040 frames, perf). Kept in the heap and reused instead.
    mallopt(M_MMAP_THRESHOLD, 256 << 20);
    mallopt(M_TRIM_THRESHOLD, 512 << 20);
    CLI::App app{"ballcal: calibration-grade sphere-centre and line-scan measurement (host tool)"};
    app.require_subcommand(1);
    app.set_version_flag("--version", std::string("ballcal ") + BALLCAL_VERSION);
    Run run;
    for (const Group &g : groups) {
        CLI::App *group = app.add_subcommand(g.name);
        group->require_subcommand(1);
        for (const auto add : g.add)
            if (add) add(group, run);
        list_commands(group, g.what);
    }
    if (unknown_command(app, argc, argv)) return EXIT_USAGE;
    try {
        app.parse(argc, argv);
    } catch (const CLI::ExtrasError &e) {
        if (unknown_option(app)) return EXIT_USAGE;
        return app.exit(e) == 0 ? EXIT_OK_ : EXIT_USAGE;
    } catch (const CLI::ParseError &e) {
        // --help and --version exit 0; every parse error (CLI11's own codes are 100-114) exits 2. CLI11's
        // message quotes the arguments it did not expect: printed line by line through printable().
        std::ostringstream err;
        const int code = app.exit(e, std::cout, err);
        std::istringstream lines(err.str());
        for (std::string line; std::getline(lines, line);) std::cerr << printable(line, false) << "\n";
        return code == 0 ? EXIT_OK_ : EXIT_USAGE;
    }
    if (!run) return EXIT_OK_; // unreachable: every group requires a subcommand with a body
    // A message can hold a file name or a board's text: printed through printable() (names already
    // escaped where the message was made are left as they are), so it cannot drive the terminal.
    try {
        return run();
    } catch (const ballcal::UsageError &e) {
        std::cerr << "ballcal: " << printable(e.what(), false) << "\n";
        return EXIT_USAGE;
    } catch (const ballcal::LinkError &e) {
        std::cerr << "ballcal: " << printable(e.what(), false) << "\n";
        return EXIT_LINK;
    } catch (const ballcal::BoardError &e) {
        std::cerr << "ballcal: the board refused: " << printable(e.what(), false) << "\n";
        return EXIT_REFUSED;
    } catch (const std::exception &e) {
        std::cerr << "ballcal: " << printable(e.what(), false) << "\n";
        return EXIT_INPUT;
    }
}
