// The camera readers' shared pieces (common/camera.cpp, common/camera_xml.cpp), not part of the API: a
// camera file's K and distortion as read, before the checks every format shares.
#pragma once
#include <string>

#include <opencv2/core.hpp>

namespace ballcal
{

struct RawCamera {
    cv::Mat K, D;
    int width = 0, height = 0;
};

// image_width / image_height as given: 1..65535 (a key left out means the size is not known). A 0 would
// switch the size check off without a word, so it is refused.
int check_image_size(long v, const char *key, const std::string &path);
// A number as the camera files write one: [-+]? (digits [. digits*] | . digits) ([eE] [-+]? digits)?
bool is_number(const std::string &t);
// OpenCV FileStorage XML (common/camera_xml.cpp).
RawCamera raw_camera_xml(const std::string &text, const std::string &path);

} // namespace ballcal
