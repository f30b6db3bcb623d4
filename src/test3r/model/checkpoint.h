#pragma once

// Activation checkpointing: a segment of the network whose intermediate activations are not kept
// for backward but recomputed from its inputs when the gradient reaches it. Memory falls to the
// segment inputs plus one segment's activations at a time, for one extra forward pass.

#include <ATen/core/Tensor.h>

#include <functional>
#include <vector>

namespace test3r::model {

// A pure function of its tensor inputs (no dropout, no state change): it is run twice.
using Segment = std::function<std::vector<at::Tensor>(const std::vector<at::Tensor>&)>;

// fn(inputs) with autograd; the graph keeps only the inputs and recomputes fn in backward.
// Gradients flow to every input that requires grad; tensors captured by fn get none, so pass
// anything that needs a gradient (prompts) as an input.
std::vector<at::Tensor> Checkpointed(const Segment& fn, const std::vector<at::Tensor>& inputs);

}  // namespace test3r::model
