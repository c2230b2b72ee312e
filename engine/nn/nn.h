// Umbrella header of the nn layer: tensors, the tape and its ops, layers, Adam and
// checkpoints. See docs/nn.md for the guide and each header for its contract.
#pragma once

#include "core/error.h"
#include "nn/checkpoint.h"
#include "nn/layers.h"
#include "nn/ops.h"
#include "nn/optim.h"
#include "nn/parameter.h"
#include "nn/tape.h"
#include "nn/tensor.h"
