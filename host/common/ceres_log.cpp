#include "common/ceres_log.h"

#include <glog/logging.h>

namespace ballcal
{
void quiet_ceres_logging()
{
    if (!google::IsGoogleLoggingInitialized()) FLAGS_minloglevel = google::GLOG_FATAL;
}
} // namespace ballcal
