// The body of `linescan simulate`: the options that shape the render's spec after the parse.
#include "cli/commands.h"

namespace ballcal::cli
{

int run_linescan_simulate(const LineSimCmd &o)
{
    LineSimOpts c = o.c;
    LineSimSpec &spec = c.spec;
    if (o.rot.size() == 3) spec.rot_deg = std::array<double, 3>{o.rot[0], o.rot[1], o.rot[2]};
    if (o.T.size() == 3) spec.T_mm = std::array<double, 3>{o.T[0], o.T[1], o.T[2]};
    if (o.aim) {
        const auto rot = spec.rot_deg;
        spec.rot_deg = LineSimSpec{}.rot_deg;
        spec.rotate_about_target(rot);
    }
    if (o.end_px != 0) spec.set_end_distortion(o.end_px);
    return cmd_linescan_simulate(c);
}

} // namespace ballcal::cli
