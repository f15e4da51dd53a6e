// The one accumulator of errors against truth (px, mm, or any unit): the RMS, the worst and the count,
// used wherever a command scores centres or projections.
#pragma once
#include <algorithm>
#include <cmath>

namespace ballcal
{

struct ErrorStats {
    double sum2 = 0, worst = 0;
    int n = 0;
    void add(double e)
    {
        sum2 += e * e;
        worst = std::max(worst, e);
        n++;
    }
    void add(const ErrorStats &o)
    {
        sum2 += o.sum2;
        worst = std::max(worst, o.worst);
        n += o.n;
    }
    // `none` when nothing was added (NAN, or 0 where a report prints a number either way)
    double rms(double none = NAN) const { return n ? std::sqrt(sum2 / n) : none; }
};

} // namespace ballcal
