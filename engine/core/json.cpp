#include "core/json.h"

#include "core/atomic_file.h"
#include "core/error.h"

namespace iwm {

Json ReadJsonFile(const std::string& path) {
  const std::string text = ReadFile(path);
  try {
    return Json::parse(text);
  } catch (const std::exception& e) {
    Fail("json: '", path, "' is not valid JSON (", e.what(), ")");
  }
}

void WriteJsonFile(const std::string& path, const Json& value, int indent) {
  WriteFileAtomic(path, value.dump(indent) + "\n");
}

}  // namespace iwm
