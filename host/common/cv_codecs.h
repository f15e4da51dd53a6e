// OpenCV's image codecs (libopencv_imgcodecs), loaded when first used.
//
// The codecs library pulls in some 120 shared libraries (GDAL, GDCM, OpenEXR, Poppler, ...), whose loading
// and relocation were 0.1 s of every start of ballcal, while a sphere detection of a PGM or PNG frame (read
// by image_io's own parsers, libpng) needs none of them. Every use of cv::imread, cv::imwrite and
// cv::imdecode in the host goes through these instead, so that the binary does not link the library
// (-Wl,--as-needed drops it) and dlopen()s it at the first TIFF read, overlay written or OpenCV baseline
// run. The functions behave as OpenCV's, but quietly: OpenCV's own reports of a failed read or write (on
// std::cerr and through its logger) are not for the user, whom the caller tells which file failed and why.
// A library that cannot be loaded, or that lacks one of them, is a std::runtime_error naming the library,
// the function and the package that holds it (the caller adds the file it was for).
#pragma once
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp> // the IMREAD_ and IMWRITE_ flags (constants only: nothing is linked)

namespace ballcal::cvcodecs
{

cv::Mat imread(const std::string &path, int flags = cv::IMREAD_COLOR);
bool imwrite(const std::string &path, cv::InputArray img, const std::vector<int> &params = {});
cv::Mat imdecode(cv::InputArray buf, int flags);

} // namespace ballcal::cvcodecs
