// A reader for the small block-style YAML subset that AutoMate's asset info uses: nested
// mappings by indentation ("key:" opens a mapping, "key: value" sets a scalar), '#'
// comments, blank lines, and scalars that are plain, 'single-' or "double-quoted". Scalars
// become JSON numbers when they parse fully as one, else strings. Anything else (lists,
// flow style, anchors, multi-line scalars) is an error naming the file and line.
// Owner: assets. Free function, thread-safe.
#pragma once

#include <string>

#include "core/json.h"

namespace iwm::assets {

Json ParseYamlLite(const std::string& text, const std::string& name);
Json ReadYamlLiteFile(const std::string& path);

}  // namespace iwm::assets
