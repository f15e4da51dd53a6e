// Progress of a long command on stderr: "  what: 12/36 (33 %), 4 s left", redrawn on one line at most 5
// times a second. Shown only when stderr is a terminal and the command's output is not --json (so logs,
// pipes and CI stay clean); finished with a newline by done() or the destructor.
#pragma once
#include <chrono>
#include <cstdio>
#include <string>

#include <unistd.h>

namespace ballcal
{

class Progress
{
  public:
    Progress(std::string what, size_t total, bool wanted = true)
        : what_(std::move(what)), total_(total), on_(wanted && isatty(2)), t0_(clock::now())
    {
    }
    Progress(const Progress &) = delete;
    Progress &operator=(const Progress &) = delete;
    ~Progress() { done(); }

    // `n` of the total are done; `note` (optional) is shown after the count, e.g. the current item.
    void update(size_t n, const std::string &note = "")
    {
        if (!on_) return;
        const auto now = clock::now();
        if (n < total_ && drawn_ && now - last_ < std::chrono::milliseconds(200)) return;
        last_ = now;
        drawn_ = true;
        const double t = std::chrono::duration<double>(now - t0_).count();
        char eta[48] = "";
        if (n > 0 && n < total_ && t > 1)
            std::snprintf(eta, sizeof eta, ", %.0f s left", t / double(n) * double(total_ - n));
        std::fprintf(stderr, "\r  %s: %zu/%zu (%.0f %%)%s%s%s\033[K", what_.c_str(), n, total_,
                     total_ ? 100.0 * double(n) / double(total_) : 100.0, eta, note.empty() ? "" : ", ",
                     note.c_str());
        std::fflush(stderr);
    }
    void done()
    {
        if (on_ && drawn_) std::fprintf(stderr, "\n");
        drawn_ = false;
        on_ = false;
    }

  private:
    using clock = std::chrono::steady_clock;
    std::string what_;
    size_t total_;
    bool on_, drawn_ = false;
    clock::time_point t0_, last_{};
};

} // namespace ballcal
