// OpenCV's image codecs loaded at first use (cv_codecs.h).
#include "common/cv_codecs.h"

#include <dlfcn.h>

#include <iostream>
#include <mutex>
#include <stdexcept>
#include <streambuf>

#include <opencv2/core/utils/logger.hpp>

// The codecs library's SONAME, from the library pkg-config names at build time (the Makefile);
// OpenCV 4.6 on Debian 12 when built otherwise.
#ifndef BALLCAL_IMGCODECS_SONAME
#define BALLCAL_IMGCODECS_SONAME "libopencv_imgcodecs.so.406"
#endif

namespace ballcal::cvcodecs
{
namespace
{

// The functions' types as <opencv2/imgcodecs.hpp> declares them, and their names as the Itanium C++ ABI
// (g++, clang) mangles them for OpenCV 4 with the C++11 std::string: cv::imread(std::string const&, int),
// cv::imwrite(std::string const&, cv::_InputArray const&, std::vector<int> const&),
// cv::imdecode(cv::_InputArray const&, int).
using ImreadFn = cv::Mat (*)(const cv::String &, int);
using ImwriteFn = bool (*)(const cv::String &, cv::InputArray, const std::vector<int> &);
using ImdecodeFn = cv::Mat (*)(cv::InputArray, int);
constexpr const char *kImread = "_ZN2cv6imreadERKNSt7__cxx1112basic_stringIcSt11char_traitsIcESaIcEEEi";
constexpr const char *kImwrite = "_ZN2cv7imwriteERKNSt7__cxx1112basic_stringIcSt11char_traitsIcESaIcEEERKNS_"
                                 "11_InputArrayERKSt6vectorIiSaIiEE";
constexpr const char *kImdecode = "_ZN2cv8imdecodeERKNS_11_InputArrayEi";

// OpenCV's codecs report a failed read or write on std::cerr and through its logger: both are quiet while any
// thread is inside one of them (a count, under a lock: the stream and the level are the process's).
class Quiet
{
  public:
    Quiet()
    {
        std::lock_guard<std::mutex> lk(m_);
        if (n_++ == 0) {
            cerr_ = std::cerr.rdbuf(&null_);
            level_ = cv::utils::logging::setLogLevel(cv::utils::logging::LOG_LEVEL_SILENT);
        }
    }
    ~Quiet()
    {
        std::lock_guard<std::mutex> lk(m_);
        if (--n_ == 0) {
            std::cerr.rdbuf(cerr_);
            cv::utils::logging::setLogLevel(level_);
        }
    }
    Quiet(const Quiet &) = delete;
    Quiet &operator=(const Quiet &) = delete;

  private:
    struct Null : std::streambuf {
        int overflow(int c) override { return c == EOF ? 0 : c; }
    };
    static inline std::mutex m_;
    static inline int n_ = 0;
    static inline std::streambuf *cerr_ = nullptr;
    static inline cv::utils::logging::LogLevel level_ = cv::utils::logging::LOG_LEVEL_WARNING;
    static inline Null null_;
};

// The Debian package of a library: libopencv_imgcodecs.so.406 is in libopencv-imgcodecs406.
std::string package_of(std::string so)
{
    const size_t at = so.find(".so.");
    std::string pkg = so.substr(0, at) + (at == std::string::npos ? "" : so.substr(at + 4));
    for (char &c : pkg)
        if (c == '_') c = '-';
    return pkg;
}

struct Codecs {
    ImreadFn imread = nullptr;
    ImwriteFn imwrite = nullptr;
    ImdecodeFn imdecode = nullptr;
    std::string error; // why the library or one of its functions could not be had
};

template <class F> F lookup(void *h, const char *sym, const char *what, std::string &error)
{
    void *p = dlsym(h, sym);
    if (!p && error.empty())
        error = std::string("OpenCV's image codecs (" BALLCAL_IMGCODECS_SONAME ") have no ") + what +
                " (a different OpenCV than ballcal was built with?)";
    return reinterpret_cast<F>(p);
}

const Codecs &codecs()
{
    static Codecs c;
    static std::once_flag once;
    std::call_once(once, [] {
        // RTLD_GLOBAL: the codecs share OpenCV's core with the rest of the process; never closed
        void *h = dlopen(BALLCAL_IMGCODECS_SONAME, RTLD_NOW | RTLD_GLOBAL);
        if (!h) {
            const char *e = dlerror();
            c.error = std::string("cannot load OpenCV's image codecs (" BALLCAL_IMGCODECS_SONAME "): ") +
                      (e ? e : "unknown error") + " (on Debian: the package " +
                      package_of(BALLCAL_IMGCODECS_SONAME) + ", whole)";
            return;
        }
        c.imread = lookup<ImreadFn>(h, kImread, "cv::imread", c.error);
        c.imwrite = lookup<ImwriteFn>(h, kImwrite, "cv::imwrite", c.error);
        c.imdecode = lookup<ImdecodeFn>(h, kImdecode, "cv::imdecode", c.error);
    });
    if (!c.error.empty()) throw std::runtime_error(c.error);
    return c;
}

} // namespace

cv::Mat imread(const std::string &path, int flags)
{
    const Codecs &c = codecs();
    Quiet q;
    return c.imread(path, flags);
}
bool imwrite(const std::string &path, cv::InputArray img, const std::vector<int> &params)
{
    const Codecs &c = codecs();
    Quiet q;
    return c.imwrite(path, img, params);
}
cv::Mat imdecode(cv::InputArray buf, int flags)
{
    const Codecs &c = codecs();
    Quiet q;
    return c.imdecode(buf, flags);
}

} // namespace ballcal::cvcodecs
