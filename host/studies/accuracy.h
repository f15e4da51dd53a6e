#pragma once
#include <string>

#include <nlohmann/json.hpp>

namespace ballcal
{
struct AccuracyOpts {
    std::string out = "docs/figures";
    int frames = 3;
    bool json_out = false;
};
// `sphere accuracy`: the core's error against truth on rendered frames, swept over the image radius, the
// noise, the distortion and the arc covered; CSV and PNG per sweep and accuracy.json in o.out (which must
// exist). Returns accuracy.json's content.
nlohmann::json accuracy_study(const AccuracyOpts &opts);
} // namespace ballcal
