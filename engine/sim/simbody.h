// The one way engine/sim includes Simbody. Debian's Simbody 3.7 is built WITHOUT NDEBUG, and
// SimTKcommon's StateImpl.h adds debug members to CacheEntryInfo under #ifndef NDEBUG: a
// Release TU (-DNDEBUG) then sees another layout than the library and realizeTopology()
// crashes (found here; checked: libSimTKcommon exports recordPrerequisiteVersions, a debug-only
// member). So Simbody is included with NDEBUG undefined, after Eigen (which has already fixed
// its own EIGEN_NO_DEBUG from NDEBUG), and NDEBUG is restored afterwards.
// Never `using namespace SimTK` at global scope (native-stack.md 10.1).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cassert>

#ifdef NDEBUG
#define IWM_SIM_RESTORE_NDEBUG
#undef NDEBUG
#endif
#include <Simbody.h>
#ifdef IWM_SIM_RESTORE_NDEBUG
#define NDEBUG
#undef IWM_SIM_RESTORE_NDEBUG
#include <cassert>  // assert() off again for our own code
#endif
