// make bench's OpenCV pipeline outside ballcal's process, the two ways one meets it (issue 38):
//   cv_loop FILE...          the loop a user writes: cv::imread each file and run GaussianBlur 5x5,
//                            Canny 50/150, findContours, fitEllipse on fresh cv::Mats, glibc's allocator
//                            as it comes (each frame-sized buffer mapped afresh and returned at free)
//   cv_loop --reuse FILE...  the same with every buffer kept from one frame to the next; run it under
//                            GLIBC_TUNABLES=glibc.malloc.mmap_threshold=...:glibc.malloc.trim_threshold=...
//                            for OpenCV at its best (what ballcal's own mallopt does for its process)
// One thread (cv::setNumThreads(1)). Prints the number of ellipses found over all files, so that the work
// cannot be optimised away; make bench times the whole process.
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

int main(int argc, char **argv)
{
    bool reuse = false;
    int first = 1;
    if (argc > 1 && !std::strcmp(argv[1], "--reuse")) {
        reuse = true;
        first = 2;
    }
    if (first >= argc) {
        std::fprintf(stderr, "usage: cv_loop [--reuse] FILE...\n");
        return 2;
    }
    cv::setNumThreads(1);
    size_t found = 0;
    cv::Mat img, blur, edges;
    std::vector<std::vector<cv::Point>> contours;
    for (int i = first; i < argc; i++) {
        if (reuse) {
            img = cv::imread(argv[i], cv::IMREAD_GRAYSCALE);
            if (img.empty()) {
                std::fprintf(stderr, "cv_loop: %s: OpenCV cannot read it\n", argv[i]);
                return 1;
            }
            cv::GaussianBlur(img, blur, cv::Size(5, 5), 0);
            cv::Canny(blur, edges, 50, 150);
            contours.clear();
            cv::findContours(edges, contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_NONE);
            for (const auto &c : contours)
                if (c.size() >= 20) found += cv::fitEllipse(c).size.width > 0;
        } else {
            const cv::Mat m = cv::imread(argv[i], cv::IMREAD_GRAYSCALE);
            if (m.empty()) {
                std::fprintf(stderr, "cv_loop: %s: OpenCV cannot read it\n", argv[i]);
                return 1;
            }
            cv::Mat b, e;
            cv::GaussianBlur(m, b, cv::Size(5, 5), 0);
            cv::Canny(b, e, 50, 150);
            std::vector<std::vector<cv::Point>> cs;
            cv::findContours(e, cs, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_NONE);
            for (const auto &c : cs)
                if (c.size() >= 20) found += cv::fitEllipse(c).size.width > 0;
        }
    }
    std::printf("%zu ellipses\n", found);
    return 0;
}
