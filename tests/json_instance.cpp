// The one instantiation of nlohmann::json's members in the sanitized tree (tests/json_extern.h).
#include <nlohmann/json.hpp>
template class nlohmann::basic_json<>;
