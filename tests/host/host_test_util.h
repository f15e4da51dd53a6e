// Helpers shared by the host test suites.
#pragma once
#include <functional>
#include <stdexcept>
#include <string>

extern "C" {
#include "bc_test.h"
}

// The call throws std::runtime_error whose message contains `needle`.
inline void expect_error(const std::function<void()> &f, const char *needle)
{
    try {
        f();
    } catch (const std::runtime_error &e) {
        if (std::string(e.what()).find(needle) == std::string::npos) {
            print_error("message '%s' does not mention '%s'\n", e.what(), needle);
            fail();
        }
        return;
    }
    print_error("no error raised (expected '%s')\n", needle);
    fail();
}
