// The interactive loop of `iwm`: line editing and history through libedit when stdin is
// a terminal, plain line reading when it is not (piped input behaves the same, without
// prompts). Like lua.c: a line is first tried as "return <line>" so expressions print
// their values ("=expr" too); a chunk that ends in <eof> reads more lines with ">> ";
// errors print with a traceback and the session goes on; Ctrl-D (end of input) exits.
// Ctrl-C interrupts a running chunk. Tab completes globals, table fields and object methods
// through iwm.complete (lua/iwm/help.lua). Main thread only.
#pragma once

#include <string>

#include "app/host.h"

namespace iwm::app {

// Runs the loop until end of input. Returns the exit status (0).
int RunRepl(Host& host, bool interactive);

}  // namespace iwm::app
