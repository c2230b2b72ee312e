// GradientReducer: how an update combines the gradients of several data-parallel copies of
// the agent (one per process) before the optimiser steps. The agent knows nothing of how
// the copies talk: bind connects an implementation over engine/dist (MPI allreduce), so the
// agent builds and runs without MPI. Without a reducer (the default) an update uses its own
// gradients only. Reduce is called from the thread that runs Agent::Update, once per
// parameter store per update (the world model's, then the policy's), with the store's whole
// contiguous gradient; it must leave every copy holding the same values (the mean), or the
// copies' weights drift apart.
#pragma once

#include <cstddef>

namespace iwm::agent {

class GradientReducer {
 public:
  virtual ~GradientReducer() = default;
  // In place: grad (n floats) becomes the mean of every copy's grad.
  virtual void Reduce(float* grad, size_t n) = 0;
};

}  // namespace iwm::agent
