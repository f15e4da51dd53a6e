// Ceres logs through glog; its findings (a rank-deficient covariance) are reported by ballcal's calls
// themselves, so its own lines to stderr are silenced: by the tool, and by libballcal and Python when the
// process has not set glog up itself (a program that has keeps its own settings).
#pragma once

namespace ballcal
{
void quiet_ceres_logging();
} // namespace ballcal
