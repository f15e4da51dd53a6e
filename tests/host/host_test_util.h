// Helpers shared by the host test suites.
#pragma once
#include <array>
#include <cstdio>
#include <functional>
#include <initializer_list>
#include <stdexcept>
#include <string>
#include <sys/wait.h>

extern "C" {
#include "bc_test.h"
}

// The call throws std::runtime_error whose message contains every one of `needles` (one call, however
// many parts of the message are checked: some calls are whole solves).
inline void expect_error(const std::function<void()> &f, std::initializer_list<const char *> needles)
{
    try {
        f();
    } catch (const std::runtime_error &e) {
        for (const char *needle : needles)
            if (std::string(e.what()).find(needle) == std::string::npos) {
                print_error("message '%s' does not mention '%s'\n", e.what(), needle);
                fail();
            }
        return;
    }
    print_error("no error raised (expected '%s')\n", *needles.begin());
    fail();
}
inline void expect_error(const std::function<void()> &f, const char *needle)
{
    expect_error(f, {needle});
}

// The command line as a user types it: `build/test/ballcal ARGS` through the shell, stdout and stderr
// together.
struct Run {
    int code;
    std::string out;
};

// A shell command's stdout and exit code.
inline Run run_shell(const std::string &cmd)
{
    FILE *p = popen(cmd.c_str(), "r");
    Run r{-1, ""};
    if (!p) return r;
    std::array<char, 4096> buf;
    size_t n;
    while ((n = fread(buf.data(), 1, buf.size(), p)) > 0) r.out.append(buf.data(), n);
    const int st = pclose(p);
    r.code = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
    return r;
}
inline Run run(const std::string &args)
{
    return run_shell("build/test/ballcal " + args + " 2>&1");
}

// The run exited `code` and its output holds every one of `needles`.
inline void expect(const Run &r, int code, std::initializer_list<const char *> needles)
{
    bool ok = r.code == code;
    for (const char *n : needles) ok = ok && r.out.find(n) != std::string::npos;
    if (!ok) {
        print_error("exit %d (expected %d), output:\n%s\n(expected to contain:", r.code, code, r.out.c_str());
        for (const char *n : needles) print_error(" '%s'", n);
        print_error(")\n");
        fail();
    }
}
inline void expect(const Run &r, int code, const char *needle)
{
    expect(r, code, {needle});
}
inline void expect(const Run &r, int code, const std::string &needle)
{
    expect(r, code, {needle.c_str()});
}
