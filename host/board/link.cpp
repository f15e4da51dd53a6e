#include "board/link.h"

#include <cerrno>
#include <cstdio>
#include <chrono>
#include <cstring>
#include <random>

#include <fcntl.h>
#include <libusb-1.0/libusb.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include "ballcal/bc_crc32.h"
#include "ballcal/bc_le.h"
#include "ballcal/bc_pblock.h"
#include "ballcal/bc_usb.h"
#include "ballcal/bc_record.h"
#include "common/exit_codes.h"

namespace ballcal
{

// ---- Unix socket -----------------------------------------------------------

namespace
{

class UnixTransport : public Transport
{
  public:
    explicit UnixTransport(const std::string &path) : path_(path)
    {
        sockaddr_un a{};
        if (path.size() >= sizeof a.sun_path) throw LinkError("unix:" + path + ": socket path too long");
        a.sun_family = AF_UNIX;
        std::memcpy(a.sun_path, path.c_str(), path.size() + 1);
        // A sim board started a moment ago (`ballcal-fw ... &` then a command) may not listen yet: it
        // renders its stage positions first (1.7 s here; 3.5 s under the sanitizers). Its socket file is
        // missing or refuses meanwhile: wait up to 10 s, saying so after 1 s.
        for (int attempt = 0;; attempt++) {
            fd_ = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
            if (fd_ < 0) throw LinkError("unix:" + path + ": socket: " + std::strerror(errno));
            if (::connect(fd_, reinterpret_cast<sockaddr *>(&a), sizeof a) == 0) break;
            const int e = errno;
            ::close(fd_);
            if ((e == ENOENT || e == ECONNREFUSED) && attempt < 200) {
                if (attempt == 20)
                    std::fprintf(stderr, "ballcal: waiting for a board on unix:%s (%s) ...\n", path.c_str(),
                                 std::strerror(e));
                ::usleep(50000);
                continue;
            }
            throw LinkError("unix:" + path + ": cannot connect (" + std::strerror(e) +
                            "); is ballcal-fw running with --link unix:" + path + "?");
        }
    }
    ~UnixTransport() override { ::close(fd_); }
    size_t read(uint8_t *buf, size_t cap, int timeout_ms) override
    {
        pollfd p{fd_, POLLIN, 0};
        int r;
        do r = ::poll(&p, 1, timeout_ms);
        while (r < 0 && errno == EINTR);
        if (r <= 0) return 0;
        ssize_t n;
        do n = ::read(fd_, buf, cap);
        while (n < 0 && errno == EINTR);
        if (n == 0) throw LinkError(name() + ": the board closed the link");
        if (n < 0) throw LinkError(name() + ": read: " + std::strerror(errno));
        return size_t(n);
    }
    void write(const uint8_t *buf, size_t n, int timeout_ms) override
    {
        size_t done = 0;
        while (done < n) {
            const ssize_t w = ::send(fd_, buf + done, n - done, MSG_NOSIGNAL | MSG_DONTWAIT);
            if (w < 0 && errno == EINTR) continue;
            if (w < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
                pollfd p{fd_, POLLOUT, 0};
                if (::poll(&p, 1, timeout_ms) <= 0) throw LinkError(name() + ": write timed out");
                continue;
            }
            if (w < 0) throw LinkError(name() + ": write: " + std::strerror(errno));
            done += size_t(w);
        }
    }
    std::string name() const override { return "unix:" + path_; }

  private:
    std::string path_;
    int fd_ = -1;
};

// ---- USB (libusb bulk) ---------------------------------------------------------

class UsbTransport : public Transport
{
  public:
    UsbTransport(uint16_t vid, uint16_t pid, const std::string &serial)
    {
        char id[32];
        std::snprintf(id, sizeof id, "usb:%04x:%04x", vid, pid);
        name_ = id + (serial.empty() ? "" : ":" + serial);
        int e = libusb_init(&ctx_);
        if (e) throw LinkError(name_ + ": libusb_init: " + libusb_error_name(e));
        libusb_device **list = nullptr;
        const ssize_t n = libusb_get_device_list(ctx_, &list);
        for (ssize_t i = 0; i < n && !h_; i++) {
            libusb_device_descriptor d{};
            if (libusb_get_device_descriptor(list[i], &d) || d.idVendor != vid || d.idProduct != pid)
                continue;
            libusb_device_handle *h = nullptr;
            if (libusb_open(list[i], &h)) continue;
            if (!serial.empty()) {
                unsigned char s[128] = {0};
                if (!d.iSerialNumber ||
                    libusb_get_string_descriptor_ascii(h, d.iSerialNumber, s, sizeof s - 1) < 0 ||
                    serial != reinterpret_cast<char *>(s)) {
                    libusb_close(h);
                    continue;
                }
            }
            if (find_endpoints(list[i]))
                h_ = h;
            else
                libusb_close(h);
        }
        if (list) libusb_free_device_list(list, 1);
        if (!h_) {
            libusb_exit(ctx_);
            throw LinkError(name_ +
                            ": no such device with a ballcal bulk interface (is the board plugged in, "
                            "and may this user open it?)");
        }
        libusb_set_auto_detach_kernel_driver(h_, 1);
        e = libusb_claim_interface(h_, iface_);
        if (e) {
            libusb_close(h_);
            libusb_exit(ctx_);
            throw LinkError(name_ + ": cannot claim interface: " + libusb_error_name(e));
        }
    }
    ~UsbTransport() override
    {
        libusb_release_interface(h_, iface_);
        libusb_close(h_);
        libusb_exit(ctx_);
    }
    size_t read(uint8_t *buf, size_t cap, int timeout_ms) override
    {
        if (rx_pos_ == rx_len_) {
            rx_pos_ = rx_len_ = 0;
            int got = 0;
            int e = libusb_bulk_transfer(h_, ep_in_, rx_, sizeof rx_, &got, unsigned(timeout_ms));
            if (e == LIBUSB_ERROR_PIPE) { // a stalled endpoint: clear the halt once and retry
                libusb_clear_halt(h_, ep_in_);
                e = libusb_bulk_transfer(h_, ep_in_, rx_, sizeof rx_, &got, unsigned(timeout_ms));
            }
            // A timeout may still have moved data (xusb.c): keep what arrived.
            if (e && e != LIBUSB_ERROR_TIMEOUT) fail("bulk IN", e);
            rx_len_ = size_t(got);
        }
        const size_t n = std::min(cap, rx_len_ - rx_pos_);
        std::memcpy(buf, rx_ + rx_pos_, n);
        rx_pos_ += n;
        return n;
    }
    void write(const uint8_t *buf, size_t n, int timeout_ms) override
    {
        size_t done = 0;
        bool cleared = false;
        const auto end = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
        while (done < n) {
            int sent = 0;
            const int e = libusb_bulk_transfer(h_, ep_out_, const_cast<uint8_t *>(buf + done), int(n - done),
                                               &sent, unsigned(timeout_ms));
            done += size_t(sent); // counted even on a timeout
            if (e == LIBUSB_ERROR_PIPE && !cleared) {
                libusb_clear_halt(h_, ep_out_);
                cleared = true;
                continue;
            }
            if (e == LIBUSB_ERROR_TIMEOUT) {
                if (std::chrono::steady_clock::now() >= end)
                    throw LinkError(name_ + ": bulk OUT timed out after " + std::to_string(done) + " of " +
                                    std::to_string(n) + " bytes");
                continue;
            }
            if (e) fail("bulk OUT", e);
        }
    }
    std::string name() const override { return name_; }

  private:
    [[noreturn]] void fail(const char *what, int e)
    {
        if (e == LIBUSB_ERROR_NO_DEVICE)
            throw LinkError(name_ + ": the board was unplugged (" + what + ": " + libusb_error_name(e) + ")");
        throw LinkError(name_ + ": " + what + ": " + libusb_error_name(e));
    }
    bool find_endpoints(libusb_device *dev)
    {
        libusb_config_descriptor *cfg = nullptr;
        if (libusb_get_active_config_descriptor(dev, &cfg) != 0 || !cfg) return false;
        bool ok = false;
        for (int i = 0; i < cfg->bNumInterfaces && !ok; i++)
            for (int a = 0; a < cfg->interface[i].num_altsetting && !ok; a++) {
                const libusb_interface_descriptor &d = cfg->interface[i].altsetting[a];
                if (d.bInterfaceClass != BC_USB_INTERFACE_CLASS) continue;
                uint8_t in = 0, out = 0;
                for (int k = 0; k < d.bNumEndpoints; k++) {
                    const libusb_endpoint_descriptor &ep = d.endpoint[k];
                    if ((ep.bmAttributes & 3) != LIBUSB_TRANSFER_TYPE_BULK) continue;
                    if (ep.bEndpointAddress & LIBUSB_ENDPOINT_IN)
                        in = ep.bEndpointAddress;
                    else
                        out = ep.bEndpointAddress;
                }
                if (in && out) {
                    ep_in_ = in;
                    ep_out_ = out;
                    iface_ = d.bInterfaceNumber;
                    ok = true;
                }
            }
        libusb_free_config_descriptor(cfg);
        return ok;
    }
    libusb_context *ctx_ = nullptr;
    libusb_device_handle *h_ = nullptr;
    uint8_t ep_in_ = 0, ep_out_ = 0;
    int iface_ = 0;
    uint8_t rx_[16 * BC_USB_BULK_MPS_HS];
    size_t rx_pos_ = 0, rx_len_ = 0;
    std::string name_;
};

uint16_t parse_hex16(const std::string &s, const std::string &dev)
{
    size_t used = 0;
    unsigned long v = 0;
    try {
        v = std::stoul(s, &used, 16);
    } catch (const std::exception &) {
        used = 0;
    }
    if (used != s.size() || s.empty() || v > 0xFFFF)
        throw UsageError(dev + ": '" + s + "' is not a 16-bit hex id (usb[:VID:PID[:SERIAL]])");
    return uint16_t(v);
}

} // namespace

std::unique_ptr<Transport> open_unix(const std::string &path)
{
    return std::make_unique<UnixTransport>(path);
}
std::unique_ptr<Transport> open_usb(uint16_t vid, uint16_t pid, const std::string &serial)
{
    return std::make_unique<UsbTransport>(vid, pid, serial);
}

std::unique_ptr<Transport> open_transport(const std::string &dev)
{
    if (dev.rfind("unix:", 0) == 0 && dev.size() > 5) return open_unix(dev.substr(5));
    if (dev == "usb") return open_usb(BC_USB_VID, BC_USB_PID, "");
    if (dev.rfind("usb:", 0) == 0) {
        std::vector<std::string> f;
        size_t a = 4;
        for (;;) {
            const size_t b = dev.find(':', a);
            f.push_back(dev.substr(a, b == std::string::npos ? b : b - a));
            if (b == std::string::npos) break;
            a = b + 1;
        }
        if (f.size() < 2 || f.size() > 3) throw UsageError(dev + ": expected usb[:VID:PID[:SERIAL]]");
        return open_usb(parse_hex16(f[0], dev), parse_hex16(f[1], dev), f.size() == 3 ? f[2] : "");
    }
    throw UsageError("'" + dev + "' is not a device: use unix:PATH (sim board) or usb[:VID:PID[:SERIAL]]");
}

// ---- client --------------------------------------------------------------------

BoardClient::BoardClient(std::unique_ptr<Transport> t, int timeout_ms, int retries)
    : t_(std::move(t)), timeout_ms_(timeout_ms), retries_(retries)
{
    bc_link_decoder_init(&dec_);
    // A fresh sequence start per session, so a board's duplicate window from
    // an earlier host never swallows this one's first commands.
    std::random_device rd;
    seq_ = uint16_t(rd());
    // Open a session: the board re-anchors its duplicate window here, so a
    // board that served another host without a disconnect in between (a USB
    // gadget stays enabled) takes this host's numbers as new.
    std::vector<uint8_t> sess = {'S', 'E', 'S', 'S'};
    for (int i = 0; i < 4; i++) sess.push_back(uint8_t(rd()));
    command(BC_MSG_PING, sess);
}

bool BoardClient::pump(int timeout_ms)
{
    uint8_t buf[2048];
    const size_t n = t_->read(buf, sizeof buf, timeout_ms);
    bc_link_frame f;
    auto take = [&](int r) {
        while (r != 0) {
            if (r > 0) {
                LinkFrame lf{f.type, f.seq, std::vector<uint8_t>(f.payload, f.payload + f.len)};
                if (f.type == BC_MSG_ACK || f.type == BC_MSG_NAK)
                    replies_.push_back(std::move(lf));
                else if (f.type == BC_MSG_RESULT || f.type == BC_MSG_LOG)
                    async_.push_back(std::move(lf));
            }
            r = bc_link_poll(&dec_, &f);
        }
    };
    if (n == 0) {
        take(bc_link_idle(&dec_, &f));
        return false;
    }
    for (size_t i = 0; i < n; i++) take(bc_link_feed(&dec_, buf[i], &f));
    return true;
}

std::vector<uint8_t> BoardClient::command(uint8_t type, const std::vector<uint8_t> &payload, int timeout_ms)
{
    if (timeout_ms < 0) timeout_ms = timeout_ms_;
    const uint16_t seq = ++seq_;
    std::vector<uint8_t> frame(BC_LINK_MAX_FRAME);
    const int n =
        bc_link_encode(type, seq, payload.data(), uint32_t(payload.size()), frame.data(), frame.size());
    if (n < 0)
        throw std::runtime_error("command payload too long (" + std::to_string(payload.size()) + " bytes)");
    st_.commands++;
    for (int attempt = 0; attempt <= retries_; attempt++) {
        if (attempt) st_.retries++;
        t_->write(frame.data(), size_t(n), timeout_ms);
        const auto end = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
        for (;;) {
            while (!replies_.empty()) {
                LinkFrame r = std::move(replies_.front());
                replies_.pop_front();
                if (r.seq != seq || r.payload.empty() || r.payload[0] != type) {
                    st_.stale_replies++; // an answer to an earlier copy or command
                    continue;
                }
                if (r.type == BC_MSG_NAK) {
                    size_t o = 1;
                    const int code =
                        r.payload.size() >= 3 ? bc_le_s16(bc_le_get16(r.payload.data(), &o)) : -1;
                    const std::string why =
                        r.payload.size() > 3 ? printable(std::string(r.payload.begin() + 3, r.payload.end()))
                                             : std::string(bc_strerror(code));
                    throw BoardError(why + " (" + bc_strerror(code) + ")", code);
                }
                return std::vector<uint8_t>(r.payload.begin() + 1, r.payload.end());
            }
            const auto left =
                std::chrono::duration_cast<std::chrono::milliseconds>(end - std::chrono::steady_clock::now())
                    .count();
            if (left <= 0) break;
            pump(int(left));
        }
        st_.timeouts++;
    }
    throw LinkError(t_->name() + ": no answer to command 0x" +
                    [&] {
                        char b[8];
                        std::snprintf(b, sizeof b, "%02x", type);
                        return std::string(b);
                    }() +
                    " after " + std::to_string(retries_ + 1) + " tries of " + std::to_string(timeout_ms) +
                    " ms");
}

bool BoardClient::next_async(LinkFrame &f, int timeout_ms)
{
    const auto end = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
    for (;;) {
        if (!async_.empty()) {
            f = std::move(async_.front());
            async_.pop_front();
            return true;
        }
        const auto left =
            std::chrono::duration_cast<std::chrono::milliseconds>(end - std::chrono::steady_clock::now())
                .count();
        if (left <= 0) return false;
        pump(int(left));
    }
}

// ---- payloads --------------------------------------------------------------------

namespace
{
void need(const std::vector<uint8_t> &p, size_t n, const char *what)
{
    if (p.size() < n)
        throw std::runtime_error(std::string(what) + " reply too short (" + std::to_string(p.size()) +
                                 " of " + std::to_string(n) + " bytes)");
}
} // namespace

BoardInfo parse_info(const std::vector<uint8_t> &p)
{
    need(p, 23, "INFO");
    BoardInfo i;
    size_t o = 0;
    const uint8_t *b = p.data();
    i.protocol = b[o++];
    i.fw_major = b[o++];
    i.fw_minor = b[o++];
    i.fw_patch = b[o++];
    i.param_seq = bc_le_get32(b, &o);
    i.slot = b[o] == 0xFF ? -1 : b[o];
    o++;
    i.factory = b[o++] != 0;
    i.slot_err[0] = bc_le_s16(bc_le_get16(b, &o));
    i.slot_err[1] = bc_le_s16(bc_le_get16(b, &o));
    i.pblock_version = b[o++];
    i.width = int(bc_le_get16(b, &o));
    i.height = int(bc_le_get16(b, &o));
    i.bits = b[o++];
    i.streaming = b[o++] != 0;
    const size_t n = b[o++];
    need(p, o + n, "INFO");
    i.board = printable(std::string(reinterpret_cast<const char *>(b + o), n));
    return i;
}

ResultRecord parse_result(const std::vector<uint8_t> &p)
{
    need(p, BC_RESULT_HEADER, "RESULT");
    bc_result_head h;
    if (bc_result_decode_head(p.data(), p.size(), &h))
        need(p, BC_RESULT_HEADER + size_t(h.n) * BC_RESULT_RECORD, "RESULT"); // says how short
    ResultRecord r;
    r.frame_seq = h.frame_seq;
    r.ts_us = h.ts_us;
    r.proc_us = h.proc_us;
    r.status = h.status;
    r.correction = h.correction;
    r.part = h.part;
    r.nparts = h.nparts;
    r.total = h.total;
    r.param_seq = h.param_seq;
    // A RESULT that contradicts itself is a fault of the board or the link, never data to print.
    const auto contradiction = [&](const std::string &what) {
        throw LinkError("RESULT of frame " + std::to_string(h.frame_seq) + " contradicts itself: " + what);
    };
    if (h.nparts == 0 || h.part >= h.nparts)
        contradiction("part " + std::to_string(h.part) + " of " + std::to_string(h.nparts));
    if (h.total > BC_MAX_SPHERES)
        contradiction("announces " + std::to_string(h.total) + " spheres (a board reports at most " +
                      std::to_string(BC_MAX_SPHERES) + ")");
    if (h.n > h.total)
        contradiction("carries " + std::to_string(h.n) + " spheres of the " + std::to_string(h.total) +
                      " it announces");
    if (h.nparts == 1 && h.n != h.total)
        contradiction("announces " + std::to_string(h.total) + " spheres and carries " + std::to_string(h.n) +
                      " in its only part");
    if (h.status != 0 && h.n != 0)
        contradiction("status " + std::to_string(h.status) + " (" + bc_strerror(h.status) + ") with " +
                      std::to_string(h.n) + " spheres");
    for (uint32_t k = 0; k < h.n; k++) {
        bc_result_rec q;
        if (bc_result_decode_rec(p.data(), p.size(), k, &q))
            throw std::runtime_error("RESULT record unreadable");
        SphereRecord s;
        s.u = q.u / 65536.0;
        s.v = q.v / 65536.0;
        s.ecx = q.ecx / 65536.0;
        s.ecy = q.ecy / 65536.0;
        s.flags = q.flags;
        s.fit_rms_px = q.fit_rms_q16 / 65536.0;
        s.edge_points = q.edge_points;
        s.arc_deg = q.arc_deg;
        s.contrast = q.contrast;
        s.sigma_u_px = q.sigma_u_q16 / 65536.0;
        s.sigma_v_px = q.sigma_v_q16 / 65536.0;
        s.rho = q.rho_q15 / 32768.0;
        s.polarity = q.polarity == BC_POL_DARK ? BC_POL_DARK : BC_POL_BRIGHT;
        r.spheres.push_back(s);
    }
    return r;
}

void check_result(const ResultRecord &record, int width, int height)
{
    if (record.spheres.size() != size_t(record.total))
        throw LinkError("RESULT of frame " + std::to_string(record.frame_seq) +
                        " contradicts itself: announces " + std::to_string(record.total) + " spheres, its " +
                        std::to_string(record.nparts) + " parts carry " +
                        std::to_string(record.spheres.size()));
    if (width <= 0 || height <= 0) return;
    // A centre can lie off the sensor (a sphere cut by the border), not a sensor's size beyond it.
    for (size_t k = 0; k < record.spheres.size(); k++) {
        const SphereRecord &s = record.spheres[k];
        for (double u : {s.u, s.ecx})
            if (!(u >= -double(width) && u <= 2.0 * width))
                throw LinkError("RESULT of frame " + std::to_string(record.frame_seq) + ": sphere " +
                                std::to_string(k) + " at u " + std::to_string(u) + " px, beyond the " +
                                std::to_string(width) + "x" + std::to_string(height) + " sensor");
        for (double v : {s.v, s.ecy})
            if (!(v >= -double(height) && v <= 2.0 * height))
                throw LinkError("RESULT of frame " + std::to_string(record.frame_seq) + ": sphere " +
                                std::to_string(k) + " at v " + std::to_string(v) + " px, beyond the " +
                                std::to_string(width) + "x" + std::to_string(height) + " sensor");
    }
}

LogRecord parse_log(const std::vector<uint8_t> &p)
{
    need(p, 1, "LOG");
    LogRecord l;
    l.level = p[0];
    for (size_t i = 1; i < p.size(); i++) l.text += (p[i] >= 32 && p[i] < 127) ? char(p[i]) : '?';
    return l;
}

std::vector<std::pair<std::string, uint32_t>> parse_stats(const std::vector<uint8_t> &p)
{
    static const char *names[] = {
        "frames",           "frame_errors",  "overruns",         "triggers",
        "trigger_bounces",  "busy_triggers", "missed_triggers",  "sensor_timeouts",
        "sensor_errors",    "seq_gaps",      "link_frames",      "crc_errors",
        "oversize_frames",  "bad_version",   "resyncs",          "commands",
        "duplicates",       "naks",          "results_sent",     "link_write_errors",
        "worst_us",         "mean_us",       "factory_defaults", "param_seq",
        "trigger_overflow", "early_frames",  "late_frames"};
    static_assert(sizeof names / sizeof names[0] == BC_STAT_COUNT, "STATS names follow enum bc_stat");
    need(p, 2, "STATS");
    size_t o = 0;
    const size_t n = bc_le_get16(p.data(), &o);
    need(p, 2 + 4 * n, "STATS");
    std::vector<std::pair<std::string, uint32_t>> out;
    for (size_t k = 0; k < n; k++) {
        const uint32_t v = bc_le_get32(p.data(), &o);
        out.emplace_back(k < BC_STAT_COUNT ? names[k] : "counter_" + std::to_string(k), v);
    }
    return out;
}

bc_params read_params(BoardClient &c, uint32_t *seq)
{
    const std::vector<uint8_t> p = c.command(BC_MSG_READ_PARAMS);
    bc_params out;
    uint32_t s = 0;
    const int e = bc_pblock_decode(p.data(), p.size(), &out, &s);
    if (e)
        throw std::runtime_error(std::string("READ_PARAMS: the board sent a bad parameter block: ") +
                                 bc_strerror(e));
    if (seq) *seq = s;
    return out;
}

uint32_t flash_params(BoardClient &c, const bc_params &params, int chunk)
{
    std::vector<uint8_t> block(BC_PBLOCK_SIZE);
    int e = bc_pblock_encode(&params, 0, block.data(), block.size());
    if (e) throw std::runtime_error(std::string("parameters do not encode: ") + bc_strerror(e));
    if (chunk < 1 || chunk > int(BC_LINK_MAX_PAYLOAD - 4)) chunk = 64;
    for (size_t off = 0; off < block.size(); off += size_t(chunk)) {
        const size_t n = std::min(block.size() - off, size_t(chunk));
        std::vector<uint8_t> m(4 + n);
        size_t o = 0;
        bc_le_put16(m.data(), &o, uint32_t(off));
        bc_le_put16(m.data(), &o, uint32_t(block.size()));
        std::memcpy(m.data() + 4, block.data() + off, n);
        c.command(BC_MSG_WRITE_PARAMS, m);
    }
    std::vector<uint8_t> crc(4);
    size_t o = 0;
    bc_le_put32(crc.data(), &o, bc_crc32(0, block.data(), block.size()));
    const std::vector<uint8_t> ack = c.command(BC_MSG_COMMIT, crc, 3000);
    if (ack.size() < 4) throw std::runtime_error("COMMIT reply too short");
    o = 0;
    const uint32_t seq = bc_le_get32(ack.data(), &o);
    // Read back and compare: the only proof that the board holds what was sent.
    uint32_t rseq = 0;
    const bc_params back = read_params(c, &rseq);
    std::vector<uint8_t> a(BC_PBLOCK_SIZE), b(BC_PBLOCK_SIZE);
    bc_pblock_encode(&params, 1, a.data(), a.size());
    bc_pblock_encode(&back, 1, b.data(), b.size());
    if (a != b || rseq != seq)
        throw std::runtime_error("flash: the parameters read back differ from those sent (board seq " +
                                 std::to_string(rseq) + ", commit seq " + std::to_string(seq) + ")");
    return seq;
}

} // namespace ballcal
