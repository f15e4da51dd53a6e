// Host side of the board link (docs/SPEC-link.md): transports (Unix socket
// for the sim board, USB bulk through libusb for a real one) and the client
// that numbers commands, retries them and waits for their ACK or NAK.
#pragma once
#include "common/exit_codes.h"
#include "common/printable.h"
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "ballcal/bc_core.h"
#include "ballcal/bc_link.h"

namespace ballcal
{

// The board refused a command (NAK) with a code and a reason.
struct BoardError : std::runtime_error {
    int code;
    BoardError(const std::string &what, int c) : std::runtime_error(what), code(c) {}
};

class Transport
{
  public:
    virtual ~Transport() = default;
    // Bytes read (0 on a timeout); throws LinkError when the peer is gone.
    virtual size_t read(uint8_t *buf, size_t cap, int timeout_ms) = 0;
    // Writes all n bytes or throws LinkError.
    virtual void write(const uint8_t *buf, size_t n, int timeout_ms) = 0;
    virtual std::string name() const = 0;
};

// DEV: "unix:PATH" or "usb[:VID:PID[:SERIAL]]" (hex VID/PID).
std::unique_ptr<Transport> open_transport(const std::string &dev);
std::unique_ptr<Transport> open_unix(const std::string &path);
std::unique_ptr<Transport> open_usb(uint16_t vid, uint16_t pid, const std::string &serial);

struct LinkFrame {
    uint8_t type = 0;
    uint16_t seq = 0;
    std::vector<uint8_t> payload;
};

struct ClientStats {
    uint32_t commands = 0, retries = 0, timeouts = 0, stale_replies = 0;
};

class BoardClient
{
  public:
    explicit BoardClient(std::unique_ptr<Transport> t, int timeout_ms = 400, int retries = 6);
    // Sends a command and returns its ACK payload after the command byte.
    // Throws BoardError on a NAK, LinkError when every retry timed out.
    std::vector<uint8_t> command(uint8_t type, const std::vector<uint8_t> &payload = {}, int timeout_ms = -1);
    // The next board-originated frame (RESULT, LOG), or false on a timeout.
    bool next_async(LinkFrame &f, int timeout_ms);
    const ClientStats &stats() const { return st_; }
    Transport &transport() { return *t_; }

  private:
    bool pump(int timeout_ms); // reads once, decodes; true if anything arrived
    std::unique_ptr<Transport> t_;
    bc_link_decoder dec_;
    std::deque<LinkFrame> async_, replies_;
    uint16_t seq_;
    int timeout_ms_, retries_;
    ClientStats st_;
};

// ---- payload decoders (docs/SPEC-link.md) ----
struct BoardInfo {
    int protocol = 0, fw_major = 0, fw_minor = 0, fw_patch = 0;
    uint32_t param_seq = 0;
    int slot = -1; // -1: factory defaults
    bool factory = false;
    int slot_err[2] = {0, 0};
    int pblock_version = 0;
    int width = 0, height = 0, bits = 0;
    bool streaming = false;
    std::string board;
};
// Text from a board (its name, a NAK's reason) is kept as printable() gives it (common/printable.h: control
// bytes and bytes that are not UTF-8 as \xHH, '\' as "\\"), so a board cannot move the cursor or
// recolour a terminal.
BoardInfo parse_info(const std::vector<uint8_t> &p);

struct SphereRecord {
    double u = 0, v = 0, ecx = 0, ecy = 0, fit_rms_px = 0;
    uint32_t flags = 0;
    int edge_points = 0, arc_deg = 0, contrast = 0;
    // the centre's 1 sigma (px; 0 or below: unknown, 1: 1 px or more, the record's saturation) and the
    // correlation of u and v; the sphere's polarity (BC_POL_BRIGHT / BC_POL_DARK)
    double sigma_u_px = 0, sigma_v_px = 0, rho = 0;
    int polarity = BC_POL_BRIGHT;
};
struct ResultRecord {
    uint32_t frame_seq = 0, proc_us = 0, param_seq = 0;
    uint64_t ts_us = 0;
    int status = 0, correction = 0, part = 0, nparts = 1, total = 0;
    std::vector<SphereRecord> spheres;
};
// Throws std::runtime_error on a malformed payload.
ResultRecord parse_result(const std::vector<uint8_t> &p);
// A frame's RESULT parts put together: as many spheres as announced, each centre within a sensor's size of
// a width x height sensor (0: unknown, not checked). Throws LinkError naming the frame.
void check_result(const ResultRecord &record, int width, int height);

struct LogRecord {
    int level = 0; // 0 info, 1 warning, 2 error
    std::string text;
};
LogRecord parse_log(const std::vector<uint8_t> &p);

// STATS: name/value pairs in wire order.
std::vector<std::pair<std::string, uint32_t>> parse_stats(const std::vector<uint8_t> &p);

// Uploads a parameter set (WRITE_PARAMS chunks, COMMIT), reads it back and
// compares; returns the new parameter sequence number. Throws unless the
// read-back matches what was sent.
uint32_t flash_params(BoardClient &c, const bc_params &params, int chunk = 64);
bc_params read_params(BoardClient &c, uint32_t *seq = nullptr);

} // namespace ballcal
