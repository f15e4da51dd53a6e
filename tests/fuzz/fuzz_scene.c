/* libFuzzer harness: the scene file parser (sim board --scene, sphere render,
 * board session). Whatever it accepts must hold its documented ranges. */
#include <stdint.h>
#include <stdlib.h>

#include "sim_scene.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    static sim_scene s; /* large: kept off the stack; fully rewritten by every parse */
    char err[256];
    if (sim_scene_parse((const char *)data, size, &s, err, sizeof err) != 0) {
        if (!err[0]) abort(); /* a refusal always says why */
        return 0;
    }
    if (s.base.nspheres < 0 || s.base.nspheres > BCR_MAX_SPHERES || s.npos < 1 ||
        s.npos > SIM_MAX_POSITIONS || s.base.bits < 8 || s.base.bits > 16 || s.base.cam.width < 8 ||
        s.base.cam.width > 8192 || s.base.cam.height < 8 || s.base.cam.height > 8192 ||
        s.base.nocc > BCR_MAX_OCCLUDERS)
        abort();
    {
        bcr_scene at;
        sim_scene_at(&s, s.npos - 1, &at);
    }
    return 0;
}
