// OpenCV's image codecs loaded at first use (cv_codecs.h).
#include "common/cv_codecs.h"

#include <dlfcn.h>

#include <mutex>
#include <stdexcept>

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
                      (e ? e : "unknown error") + " (is libopencv-imgcodecs installed?)";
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
    return codecs().imread(path, flags);
}
bool imwrite(const std::string &path, cv::InputArray img, const std::vector<int> &params)
{
    return codecs().imwrite(path, img, params);
}
cv::Mat imdecode(cv::InputArray buf, int flags)
{
    return codecs().imdecode(buf, flags);
}

} // namespace ballcal::cvcodecs
