// GradientReducer: how an update combines the gradients of several data-parallel copies of
// the agent (one per process) before the optimiser steps. The agent knows nothing of how
// the copies talk: bind connects an implementation over engine/dist (MPI allreduce), so the
// agent builds and runs without MPI. Without a reducer (the default) an update uses its own
// gradients only. Reduce is called from the thread that runs Agent::Update, once per
// parameter store per update (the world model's, then the policy's), with the store's whole
// contiguous gradient; it must leave every copy holding the same values (the mean), or the
// copies' weights drift apart. Sum carries the update's small statistics (the running Q
// scale's batch range, the observation-normalisation moments, agent.h) the same way, so
// that these too stay the same on every copy.
#pragma once

#include <cstddef>

namespace iwm::agent {

class GradientReducer {
 public:
  virtual ~GradientReducer() = default;
  // In place: grad (n floats) becomes the mean of every copy's grad.
  virtual void Reduce(float* grad, size_t n) = 0;
  // In place: v (n doubles) becomes the sum over every copy. Default: a single copy.
  virtual void Sum(double* v, size_t n) {
    (void)v;
    (void)n;
  }
  // The number of copies (what Sum adds up).
  virtual int copies() const { return 1; }
};

}  // namespace iwm::agent
