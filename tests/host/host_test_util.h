// Helpers shared by the host test suites.
#pragma once
#include <functional>
#include <initializer_list>
#include <stdexcept>
#include <string>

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
