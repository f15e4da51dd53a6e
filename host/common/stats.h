// The one accumulator of errors against truth (px, mm, or any unit): the RMS, the worst and the count,
// used wherever a command scores centres or projections.
#pragma once
#include <algorithm>
#include <cmath>
#include <vector>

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

// The upper median of v (element n/2 in order; taken by value: nth_element reorders it); `none` when v is
// empty (NAN, or 0 where a robust scale feeds a bound that must stay a number).
inline double median(std::vector<double> v, double none = NAN)
{
    if (v.empty()) return none;
    std::nth_element(v.begin(), v.begin() + long(v.size() / 2), v.end());
    return v[v.size() / 2];
}

// The sample standard deviation of v (n - 1); NAN for fewer than two values.
inline double sample_sd(const std::vector<double> &v)
{
    if (v.size() < 2) return NAN;
    double m = 0, q = 0;
    for (double x : v) m += x / double(v.size());
    for (double x : v) q += (x - m) * (x - m) / double(v.size() - 1);
    return std::sqrt(q);
}

// The robust solves' one rule for an observation that disagrees with the rest: the index of the largest
// of v if it is over `floor` and over `factor` times the median of v, else -1. The median goes to *med.
inline long standout(const std::vector<double> &v, double floor, double factor, double *med)
{
    *med = median(v);
    if (v.empty()) return -1;
    const long worst = long(std::max_element(v.begin(), v.end()) - v.begin());
    return v[size_t(worst)] > std::max(floor, factor * *med) ? worst : -1;
}

} // namespace ballcal
