#pragma once
#include <string>

namespace ballcal
{
struct AccuracyOpts {
    std::string out = "docs/figures";
    int frames = 3;
    bool json_out = false;
};
int cmd_accuracy(const AccuracyOpts &o);
} // namespace ballcal
