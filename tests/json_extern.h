// make test's compile budget: nlohmann::json's member functions are compiled once for the sanitized tree,
// in tests/json_instance.cpp (one of the objects of build/test/libballcal_host.so), instead of in every
// file that uses them (1-5 s of each suite's compile). The Makefile force-includes this header into every
// C++ file of build/test/; the product (build/sim) compiles as before.
#pragma once
#include <nlohmann/json.hpp>
extern template class nlohmann::basic_json<>;
