// Aravis 0.8 helpers shared by the line-scan acquisition and live sphere detection: owning pointers, a
// GError check that throws LinkError naming the device and step, opening a camera (a missing one
// names the cameras seen), and an image buffer's bytes.
#pragma once
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>

#include <arv.h>

namespace ballcal::arv
{

struct Unref {
    void operator()(void *p) const
    {
        if (p) g_object_unref(p);
    }
};
template <class T> using GPtr = std::unique_ptr<T, Unref>;

// GError to an exception: LinkError("DEV: WHAT: message").
void check(GError *&e, const std::string &dev, const std::string &what);
// An in-process fake camera's id ("Fake_1"): the Fake interface is enabled for it.
bool is_fake_id(const std::string &id);
// Opens camera `id`; LinkError listing the cameras seen when it cannot. `protocol` gets GigEVision,
// USB3Vision or Fake.
GPtr<ArvCamera> open_camera(const std::string &id, std::string &protocol);
// The image part's bytes of a buffer, or nullptr. A fill-pattern callback cannot set the buffer's
// received size (Aravis 0.8.26 keeps it private), so frames from the in-process fake report 0 bytes:
// the bound is then `capacity`, the size of the buffer this program allocated.
const uint8_t *image_bytes(ArvBuffer *b, size_t *size, size_t capacity);

} // namespace ballcal::arv
