#pragma once
#include <string>
#include <vector>

namespace ballcal
{
struct BenchOpts {
    std::vector<std::string> frames, truths, cameras;
    int reps = 20;
    bool json_out = false;
};
int cmd_bench(const BenchOpts &o);
} // namespace ballcal
