// The exit codes of every `ballcal` command: one contract that scripts can test (docs/robustness.md,
// "Exit codes"). The command bodies return them; main() maps exceptions and CLI11's parse errors to them.
#pragma once
#include <stdexcept>

namespace ballcal
{

enum Exit {
    EXIT_OK_ = 0,       // the command did its job
    EXIT_USAGE = 2,     // the command line is wrong: an unknown command or option, a value out of range
    EXIT_INPUT = 3,     // an input file or its data is bad or degenerate: the message names it and what to do
    EXIT_NO_RESULT = 4, // ran, but the result the command exists for is missing or failed its own check
    EXIT_LINK = 5,      // no board, unplugged, no answer after the retries, a camera that does not answer
    EXIT_REFUSED = 6,   // the board refused a command (its reason is printed)
};

// A request that is wrong as written (a malformed --device string, options that contradict each other)
// found after CLI11's parse: main() reports it as usage (exit 2). Any other std::exception is bad input.
struct UsageError : std::runtime_error {
    using std::runtime_error::runtime_error;
};
// The link failed: the device is gone, unplugged, or never answered (a board, a camera): exit 5.
struct LinkError : std::runtime_error {
    using std::runtime_error::runtime_error;
};

} // namespace ballcal
