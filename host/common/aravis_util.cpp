#include "common/aravis_util.h"

#include "common/exit_codes.h"

namespace ballcal::arv
{

const uint8_t *image_bytes(ArvBuffer *b, size_t *size, size_t capacity)
{
    size_t part = 0, all = 0;
    const auto *img = static_cast<const uint8_t *>(arv_buffer_get_image_data(b, &part));
    const auto *base = static_cast<const uint8_t *>(arv_buffer_get_data(b, &all));
    if (!img || !base || img < base) return nullptr;
    const size_t off = size_t(img - base);
    if (!all) all = capacity;
    if (off > all) return nullptr;
    *size = part ? part : all - off;
    return img;
}

void check(GError *&e, const std::string &dev, const std::string &what)
{
    if (!e) return;
    const std::string m = e->message ? e->message : "unknown error";
    g_clear_error(&e);
    throw LinkError(dev + ": " + what + ": " + m);
}

bool is_fake_id(const std::string &id)
{
    return id.rfind("Fake_", 0) == 0;
}

GPtr<ArvCamera> open_camera(const std::string &id, std::string &protocol)
{
    if (is_fake_id(id)) arv_enable_interface("Fake");
    GError *e = nullptr;
    GPtr<ArvCamera> cam(arv_camera_new(id.c_str(), &e));
    if (!cam) {
        std::string seen;
        arv_update_device_list();
        for (unsigned i = 0; i < arv_get_n_devices(); i++)
            seen += std::string(i ? ", " : "") + arv_get_device_id(i);
        const std::string m = e && e->message ? e->message : "not found";
        g_clear_error(&e);
        throw LinkError(id + ": cannot open the camera (" + m +
                        "); cameras seen: " + (seen.empty() ? "none" : seen));
    }
    ArvCamera *c = cam.get();
    protocol = arv_camera_is_gv_device(c) ? "GigEVision" : arv_camera_is_uv_device(c) ? "USB3Vision" : "Fake";
    return cam;
}

} // namespace ballcal::arv
