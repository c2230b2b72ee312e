// Shared by the iwm.nn binding files (bind_nn.cpp: tensors, the tape, Vars and losses;
// bind_nn_modules.cpp: layers and Adam). Not a public header.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "bind/runtime.h"
#include "nn/nn.h"

namespace iwm::bind::nn_bind {

inline constexpr const char* kTensor = "iwm.nn.Tensor";
inline constexpr const char* kTape = "iwm.nn.Tape";
inline constexpr const char* kVar = "iwm.nn.Var";
inline constexpr const char* kModule = "iwm.nn.Module";
inline constexpr const char* kAdam = "iwm.nn.Adam";

struct LTape {
  nn::Tape tape;
  uint64_t generation = 0;                  // bumped on reset: older Vars are stale
  std::vector<std::shared_ptr<void>> keep;  // modules whose parameters the nodes read
};

struct LVar {
  std::shared_ptr<LTape> tape;
  uint64_t generation;
  int32_t id;
};

const std::shared_ptr<nn::Tensor>& CheckTensor(lua_State* L, int idx, const char* fn);
void PushTensor(lua_State* L, nn::Tensor t);
nn::Var CheckVar(lua_State* L, int idx, const char* fn, std::shared_ptr<LTape>* tape_out = nullptr);
void PushVar(lua_State* L, const std::shared_ptr<LTape>& tape, nn::Var v);

// Registers Module and Adam and adds their constructors to the iwm.nn table at module_idx.
void OpenNnModules(lua_State* L, int module_idx);

}  // namespace iwm::bind::nn_bind
