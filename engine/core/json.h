// JSON for the engine: Debian's nlohmann-json, plus file helpers that name the file in
// every error. Written files go through WriteFileAtomic.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

namespace iwm {

using Json = nlohmann::json;

Json ReadJsonFile(const std::string& path);
void WriteJsonFile(const std::string& path, const Json& value, int indent = 2);

}  // namespace iwm
